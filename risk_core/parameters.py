"""Platoon dynamics and risk parameters, validated once."""

from __future__ import annotations

from dataclasses import dataclass

from risk_core._validation import check_c, check_eps, check_platoon, check_positive
from risk_core.serialization import Record

__all__ = ["PlatoonParameters"]


@dataclass(frozen=True)
class PlatoonParameters(Record):
    """Dynamics and risk parameters; the defaults are the paper's case study (Section VI)."""

    tau: float = 0.01
    beta: float = 1 / 3
    g: float = 1.0
    d: float = 1.01
    c: float = 1.21
    eps: float = 0.1

    def __post_init__(self) -> None:
        check_platoon(tau=self.tau, beta=self.beta, g=self.g)
        check_positive("d", self.d)
        check_c(self.c)
        check_eps(self.eps)
