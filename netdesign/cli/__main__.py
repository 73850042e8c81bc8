"""``python -m netdesign.cli``."""

from netdesign.cli.main import main

raise SystemExit(main())
