import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

# The paper's case study (Section VI).
CASE = dict(tau=0.01, beta=1 / 3, g=1.0, d=1.01, c=1.21, eps=0.1)


@pytest.fixture
def case():
    return dict(CASE)
