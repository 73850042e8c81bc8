"""The report lines on the eigenvalue ceiling set by ``--min-delay-margin`` and ``--weight-error`` (design and
resilient reports alike)."""

from __future__ import annotations

from netdesign.cli.common import num

__all__ = ["label_robust_ceiling", "robust_line"]


def label_robust_ceiling(text: str, robust) -> str:
    """The report's ``ceiling:`` line names what binds, not ``(value)``, when ``--min-delay-margin`` or
    ``--weight-error`` set the ceiling (before: ``lambda_n <= 156.71 (value)`` with the stability ceiling binding)."""
    if robust is None:
        return text
    rho = f", divided by 1 + rho = {num(1 + robust.weight_error)}" if robust.weight_error else ""
    what = {"stability": "the stability ceiling", "monotone": "the monotone ceiling", "value": "--ceiling",
            "delay_margin": "--min-delay-margin"}.get(robust.binding, robust.binding)
    label = f" ({what} binds{rho}: see the ceiling constraints)"
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("ceiling: lambda_n <= ") and " (value)" in line:
            lines[i] = line.replace(" (value)", label, 1)
            break
    return "\n".join(lines)


def robust_line(robust) -> str:
    """The ``ceiling constraints:`` line of a report (every constraint, which binds, the ceiling) after a newline,
    or ``""`` without them."""
    if robust is None:
        return ""
    parts = [f"{robust.base_mode} ceiling {num(robust.base)}"]
    if robust.delay_margin_ceiling is not None:
        parts.append(f"delay margin >= {num(robust.min_delay_margin)} needs lambda_n <= "
                     f"{num(robust.delay_margin_ceiling)}")
    text = f"ceiling constraints: {'; '.join(parts)}: {robust.binding} binds"
    if robust.weight_error:
        text += (f"; divided by 1 + rho = {num(1 + robust.weight_error)} for weight errors |delta_e| <= "
                 f"{num(robust.weight_error)}")
    return "\n" + text + f" -> lambda_n <= {num(robust.value)}"
