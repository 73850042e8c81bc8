"""What the subcommands share: argument types, the platoon options, problem resolution, output.

Every subcommand module imports this one; beyond it, ``budgets`` borrows the design options and
``design`` hands ``--resilient`` to :mod:`netdesign.cli.resilient` (no import runs back), and the entry
point (:mod:`netdesign.cli.main`) imports them all.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

import risk_core as rc
from netdesign.problems import Problem, load_problem, weighted_graph
from risk_core._validation import LONG_RUN_SECONDS, check_run_time


def num(x: float, digits: int = 6) -> str:
    """A number for a table: ``inf`` spelled out, otherwise ``digits`` significant digits."""
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def table(headers: list[str], rows: list[list[object]]) -> str:
    """Right-aligned columns under a header line."""
    cells = [headers] + [[c if isinstance(c, str) else num(c) if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


DEFAULT_GRAPH = "pcycle:11:4"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        """As argparse's, with a hint for an unknown option: the sub-command's option it is close to.

        ``netdesign design --graph SPEC`` said only "unrecognized arguments: --graph"; now it names
        ``--candidates`` (the sub-command's network option), and a misspelt ``--grph`` names ``--graph``.
        """
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}{_unknown_option_hint(self, namespace, extras)}")
        return namespace


#: Options of one sub-command that users give to another: the option there that means the same network.
_NETWORK_OPTION = {"--graph": ("--candidates", "the candidate edges to design on"),
                   "--candidates": ("--graph", "the network to assess")}


def _unknown_option_hint(parser: argparse.ArgumentParser, namespace: argparse.Namespace, extras: list[str]) -> str:
    """"; did you mean --X?" for the first unknown option close to one of the chosen sub-command's options."""
    import difflib

    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    chosen = sub.choices.get(getattr(namespace, "command", None) or "") if sub is not None else None
    options = [o for o in (chosen or parser)._option_string_actions if o.startswith("--")]
    for extra in extras:
        name = extra.split("=", 1)[0]
        if not name.startswith("--"):
            continue
        other = _NETWORK_OPTION.get(name)
        if other is not None and other[0] in options:
            return f"; 'netdesign {namespace.command}' takes {other[0]} SPEC ({other[1]})"
        close = difflib.get_close_matches(name, options, n=1, cutoff=0.75)
        if close:
            return f"; did you mean {close[0]}?"
    return ""


def _number(name: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = rc._validation.parse_number(text, name)
        except rc.InvalidParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return value
    return parse


def _bounded(name: str, *, allow_zero: bool) -> Callable[[str], float]:
    """An argparse type: a finite number ``> 0`` (or ``>= 0`` with ``allow_zero``), the error naming the option.

    Checked at parse time so that the message names ``--budget``, not the library's keyword ``budget``.
    """
    finite = _number(name)

    def parse(text: str) -> float:
        value = finite(text)
        if value < 0 or (value == 0 and not allow_zero):
            raise argparse.ArgumentTypeError(f"{name} must be {'>= 0' if allow_zero else 'positive'}, got {text!r}")
        return value
    return parse


def positive(name: str) -> Callable[[str], float]:
    """An argparse type: a positive finite number (``--budget``, ``--max-weight``, ``--horizon``)."""
    return _bounded(name, allow_zero=False)


def nonnegative(name: str) -> Callable[[str], float]:
    """An argparse type: a finite number ``>= 0`` (``--target-risk``, ``--min-weight``, ``--burn-in``)."""
    return _bounded(name, allow_zero=True)


def _count(name: str, low: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= low``, with a one-line error naming the option."""

    def parse(text: str) -> int:
        try:
            value = rc._validation.parse_integer(text, name)
        except rc.InvalidParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {text!r}")
        return value
    return parse


def graph_option(text: str) -> str:
    """The argparse type of ``--graph``: a SPEC or a CSV path; empty is an error (it used to mean the default)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"--graph must not be empty; {rc.graphs._SPEC_HELP}")
    return text


def add_platoon_options(p: argparse.ArgumentParser, *, graph: bool = True) -> None:
    """The options shared by ``risk``, ``spacing``, ``design``, ``budgets`` and ``simulate``."""
    p.add_argument("problem", nargs="?", help="problem file (TOML) or canned problem name; default: the paper's case study")
    if graph:
        p.add_argument("--graph", type=graph_option, metavar="SPEC", help="complete:N, path:N, cycle:N, pcycle:N:P, band:N:R, "
                       "geometric:N:D:SEED, communities:N:B:SEED or a CSV edge "
                       f"list with header u,v,weight (default: the problem's graph, else {DEFAULT_GRAPH})")
        p.add_argument("--weights", metavar="W", help="edge weight of a named family: a number or random:LO:HI:SEED")
    for name, help_ in (("tau", "communication delay (default 0.01)"), ("beta", "position gain (default 1/3)"),
                        ("g", "disturbance intensity (default 1)"), ("d", "desired spacing (default 1.01)"),
                        ("c", "extreme-event offset, >= 1 (default 1.21)"), ("eps", "level in (0, 1) (default 0.1)")):
        p.add_argument(f"--{name}", type=_number(f"--{name}"), help=help_)
    p.add_argument("--json", action="store_true", help="print one strict JSON object on stdout")


def resolve_problem(args: argparse.Namespace) -> Problem:
    """The problem file (or the default case study) with command-line overrides applied.

    ``--graph ''`` is an error (not the default graph); ``--weights`` on a CSV edge list is an error,
    since the file carries its own weights.
    """
    if args.problem is not None and not args.problem.strip():  # '' used to mean the case study, silently
        raise rc.InvalidParameterError("PROBLEM must not be empty: give a problem file or a canned problem name "
                                       "(`netdesign problems`), or leave it out for the paper's case study")
    problem = load_problem(args.problem) if args.problem else load_problem("paper_case_study")
    overrides = {k: getattr(args, k) for k in ("tau", "beta", "g", "d", "c", "eps") if getattr(args, k, None) is not None}
    try:
        params = rc.PlatoonParameters(**{**asdict(problem.params), **overrides})
    except rc.InvalidParameterError as exc:
        raise rc.InvalidParameterError(f"--{exc}") from None
    changes = {"params": params}
    graph = getattr(args, "graph", None)
    if graph is not None:
        changes["graph_spec"] = graph
    weights = getattr(args, "weights", None)
    if weights is not None:
        spec = changes.get("graph_spec", problem.graph_spec)
        if spec is not None and not rc.is_family_spec(spec):
            raise rc.InvalidParameterError(
                f"--weights {weights!r}: the CSV edge list {spec!r} carries its own weights; --weights applies to "
                "the named families (complete:N, ..., geometric:N:D:SEED): remove it or edit the file")
        changes["weights"] = weights
    return replace(problem, **changes)


def graph_spec(problem: Problem, args: argparse.Namespace) -> str:
    """The SPEC of the network to assess; an error for a problem file without a ``[graph]`` table."""
    if problem.graph_spec:
        return problem.graph_spec
    raise rc.InvalidParameterError(
        f"problem {problem.name!r} has no [graph] table, so there is no network to assess; give one with "
        f"--graph SPEC, or design one with `netdesign design {args.problem or ''}`".rstrip())


#: The graph of a SPEC with the weights option applied: :func:`netdesign.problems.weighted_graph`, the
#: builder the studies use too (a CSV file keeps its own weights; a weights option with it is an error).
build_graph = weighted_graph


def _emit(obj: dict, args: argparse.Namespace, text: str) -> None:
    """Write the report on the real stdout (see :func:`json_stdout`): under ``--json`` one strict JSON object.

    A stdout that cannot be written (closed, a full disk) is an error naming it (exit 2), not an
    internal error; a closed pipe (``| head``) is not an error.
    """
    stream = getattr(args, "json_stream", None) or sys.stdout
    if stream is None:
        raise rc.InvalidParameterError("standard output is closed: nowhere to write the report; "
                                       "redirect it to a file or /dev/null instead of closing it")
    payload = json.dumps(rc.json_ready(obj), allow_nan=False) + "\n" if args.json else text.rstrip("\n") + "\n"
    try:
        stream.write(payload)
        stream.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise rc.InvalidParameterError(f"cannot write the report to standard output: "
                                       f"{exc.strerror or exc}") from None


@contextmanager
def json_stdout(args: argparse.Namespace) -> Iterator[None]:
    """Send file descriptor 1 to stderr for the whole command; the report goes to the original stdout.

    Solvers' C code (SCS, Clarabel) writes to fd 1 directly, below Python's ``sys.stdout`` (SCS's
    ``Failure:error in project_cones``, say). While the command runs fd 1 is a duplicate of fd 2, and
    ``args.json_stream`` writes to the saved original stdout, so nothing but the report (the text, or
    under ``--json`` the one JSON object) reaches it. When ``sys.stdout`` is not fd 1 (captured in a
    test, say) nothing is redirected.
    """
    try:
        real = sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):
        real = False
    if not real:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    args.json_stream = os.fdopen(os.dup(saved), "w", encoding="utf-8")
    try:
        yield
    finally:
        try:
            sys.stdout.flush()
            args.json_stream.close()
        except OSError:  # the report's own write already failed and said so
            pass
        os.dup2(saved, 1)
        os.close(saved)


def _params_line(p: rc.PlatoonParameters) -> str:
    # eps in (0, 1): six digits printed 0.9999999999 as 'eps=1', a level that is not allowed
    eps = num(p.eps) if 0 < float(num(p.eps)) < 1 else repr(float(p.eps))
    return f"tau={num(p.tau)}  beta={num(p.beta)}  g={num(p.g)}  d={num(p.d)}  c={num(p.c)}  eps={eps}"


def format_risk(report: rc.RiskReport, spec: str, *, remedy: str = "") -> str:
    """Readable table of a :class:`risk_core.RiskReport`.

    ``remedy`` is added to the line that explains infinite risks (e.g. ``"or a larger budget"`` for a design).
    """
    lam = report.eigenvalues
    b = report.bounds
    rows = [[p.pair, p.sigma, p.var, p.cvar, p.evar] for p in report.pairs]
    lam2 = "not computed" if math.isnan(lam[1]) else num(lam[1])
    lines = [
        f"platoon of {lam.size} vehicles, graph {spec}",
        _params_line(report.parameters),
        (f"lambda_2 = {lam2}, lambda_n = {num(lam[-1])}; stability ceiling {num(report.stability_ceiling)}, "
         f"monotone ceiling {num(report.monotone_ceiling)}"),
        report.stability_message,
        "",
        table(["pair", "sigma", "VaR", "CVaR", "EVaR"], rows),
        "",
        (f"EVaR bounds from lambda_2, lambda_n (Theorem 2, corrected): {num(b.lower)} <= EVaR_j <= {num(b.upper)}  "
         f"[{_theorem_status(report)}]"),
        f"EVaR bounds from min/max f over the spectrum (always valid): {num(b.spectrum_lower)} <= EVaR_j <= {num(b.spectrum_upper)}",
    ]
    lines += _infinite_summary(report, remedy)
    lines += _void_upper_bound(report)
    notes = sorted({p.note for p in report.pairs if p.note and not p.note.startswith(rc.INFINITE_RISK)})
    lines += [f"note: {n}" for n in notes]
    return "\n".join(lines)


def _void_upper_bound(report: rc.RiskReport) -> list[str]:
    """Why Theorem 2's upper bound is ``inf`` on a stable connected platoon whose risks are finite or not.

    ``kappa* = d_eps / (2 sqrt(c1 f(lambda_2 tau, beta tau)))`` <= 1 means the bound's sigma,
    ``sqrt(2 c1 f) = d / (kappa* sqrt(-2 ln eps))``, leaves no positive EVaR threshold: the bound is void.
    Before, ``netdesign risk`` (the case study) printed ``1.25454 <= EVaR_j <= inf`` without a word.
    """
    b, p = report.bounds, report.parameters
    if not (math.isinf(b.upper) and 0 < b.kappa_upper <= 1 and report.stable and report.steady.n_components == 1):
        return []
    k = rc.measure_factor("evar", p.eps)
    return [f"the upper bounds are inf because they are void, not a risk: Theorem 2 bounds every sigma_j by "
            f"sqrt(2 c1 f(lambda_2 tau, beta tau)) = {num(p.d / (b.kappa_upper * k), 4)}, at least "
            f"d / sqrt(-2 ln eps) = {num(p.d / k, 4)}, where the EVaR threshold d - sigma sqrt(-2 ln eps) is <= 0 "
            f"(kappa* = {num(b.kappa_upper, 4)} <= 1); the always-valid bound uses max_k f, no smaller"]


def _theorem_status(report: rc.RiskReport) -> str:
    """Why Theorem 2's bounds hold or do not: disconnected, unstable, or lambda_n above the monotone ceiling."""
    if report.bounds.theorem_valid:
        return "valid: lambda_n <= monotone ceiling"
    if report.steady.n_components > 1:
        return f"NOT valid: the graph is disconnected ({report.steady.n_components} components)"
    if not report.stable:
        return "NOT valid: the platoon is unstable"
    return "NOT valid: lambda_n above the monotone ceiling"


def _infinite_summary(report: rc.RiskReport, remedy: str) -> list[str]:
    """One line on the pairs whose finite sigma is too large for the spacing (their risk is inf), and on the
    pairs whose sigma is infinite (unstable, or vehicles in two components): no spacing helps those."""
    bad = [p for p in report.pairs if p.note.startswith(rc.INFINITE_RISK)]
    hopeless = [p for p in report.pairs if not np.isfinite(p.sigma)]
    if not bad:
        return []
    p = report.parameters
    worst = max(q.sigma for q in bad)
    k = {m: rc.measure_factor(m, p.eps) for m in rc.MEASURES}
    finite = ", ".join(f"{num(k[m] * worst, 4)} ({_NAMES[m]})" for m in rc.MEASURES if k[m] * worst >= p.d)
    if hopeless:
        pairs = ", ".join(str(q.pair) for q in hopeless[:10]) + (", ..." if len(hopeless) > 10 else "")
        return [(f"infinite risk for {len(bad)} of {len(report.pairs)} pairs with finite sigma up to {num(worst, 4)}: "
                 f"too large for the spacing d = {num(p.d)} (the threshold d - k sigma is <= 0); their risks are "
                 f"finite for a spacing d > {finite}; the {len(hopeless)} pair{'s' if len(hopeless) > 1 else ''} "
                 f"with infinite sigma (pair{'s' if len(hopeless) > 1 else ''} {pairs}) "
                 f"{'stay' if len(hopeless) > 1 else 'stays'} infinite at every spacing{f', {remedy}' if remedy else ''}")]
    return [(f"infinite risk for {len(bad)} of {len(report.pairs)} pairs: sigma up to {num(worst, 4)} is too large "
             f"for the spacing d = {num(p.d)} (the threshold d - k sigma is <= 0); every risk is finite for a spacing "
             f"d > {finite}{f', {remedy}' if remedy else ''}")]


_NAMES = {"var": "VaR", "cvar": "CVaR", "evar": "EVaR"}


#: Output options of each sub-command: attribute -> ("file", None), ("figure", None) or ("dir", None).
#: :func:`check_outputs` validates them all before the command does any work.
OUTPUTS: dict[str, dict[str, tuple[str, str | None]]] = {
    "design": {"out": ("file", None), "plot": ("figure", None)},
    "budgets": {"out": ("dir", None), "plot": ("figure", None)},
    "study": {"out": ("dir", None), "plot": ("figure", None)},
}


def display_path(path: str | os.PathLike) -> str:
    """A path as printed to the user: normalised (``results/`` and ``results//`` are ``results``)."""
    return os.path.normpath(os.fspath(path))


def _probe(folder: Path) -> str | None:
    """Why no file can be created in the existing folder ``folder`` (None when one can: tried, not guessed)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".netdesign-probe-")
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(name)
    return None


def check_output_path(path: str | os.PathLike, option: str, *, kind: str = "file", suffix: str | None = None) -> Path:
    """Validate an output path before any work, so that a long run never ends in a write error.

    Parameters
    ----------
    path : str or PathLike
        The path given on the command line (missing parent folders are allowed: they are created).
    option : str
        The option's name for messages (``"--plot"``).
    kind : {"file", "figure", "dir"}
        A file to be written, a figure file (its extension must name a format matplotlib writes, see
        :func:`netdesign.plots._common.figure_format`), or a results directory.
    suffix : str, optional
        The required file-name suffix (``".png"``); checked case-insensitively.

    Returns
    -------
    Path

    Raises
    ------
    risk_core.InvalidParameterError
        Empty path, wrong suffix, an existing path of the other kind, a parent that is a file, or a
        folder where a file cannot be created (tried with a temporary file that is removed again).

    Examples
    --------
    >>> check_output_path("figures/out.png", "--plot", suffix=".png").name
    'out.png'
    >>> check_output_path("out.csv", "--out", suffix=".png")
    Traceback (most recent call last):
    ...
    risk_core.exceptions.InvalidParameterError: --out 'out.csv': must be a .png file
    """
    text = os.fspath(path)
    if kind == "figure":
        from netdesign.plots._common import figure_format

        figure_format(text, option)
        kind = "file"
    if not str(text).strip():
        what = "file" if kind == "file" else "directory"
        raise rc.InvalidParameterError(f"{option} must not be empty; give a {what}")
    p = Path(text)
    if kind == "file" and suffix and p.suffix.lower() != suffix:
        raise rc.InvalidParameterError(f"{option} {text!r}: must be a {suffix} file")
    if kind == "file" and p.is_dir():
        raise rc.InvalidParameterError(f"{option} {text!r}: is a directory, not a file")
    if kind == "dir" and p.exists() and not p.is_dir():
        raise rc.InvalidParameterError(f"{option} {text!r}: exists and is not a directory")
    if kind == "file" and p.exists() and not os.access(p, os.W_OK):
        raise rc.InvalidParameterError(f"{option}: cannot write {text!r}: the file exists and is not writable")
    folder = p if kind == "dir" else p.parent
    folder = Path(os.path.abspath(folder))
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise rc.InvalidParameterError(f"{option}: cannot write {text!r}: {display_path(folder)!r} is a file, not a "
                                       "directory")
    why = _probe(folder)
    if why is not None:
        raise rc.InvalidParameterError(f"{option}: cannot write {text!r}: no file can be created in "
                                       f"{display_path(folder)!r} ({why})")
    return p


def check_outputs(args: argparse.Namespace) -> None:
    """Validate every output path of the command (see :data:`OUTPUTS`) and ``--resume`` needing ``--out``.

    Called by :func:`netdesign.cli.main.main` after parsing and before the command runs.
    """
    options = OUTPUTS.get(getattr(args, "command", None) or "", {})
    for name, (kind, suffix) in options.items():
        value = getattr(args, name, None)
        if value is None or (value == "" and (args.command, name) == ("study", "plot")):
            continue  # not given; study --plot without a file: DIR/study.png, checked with --out
        check_output_path(value, f"--{name}", kind=kind, suffix=suffix)
    if getattr(args, "resume", False) and not getattr(args, "out", None):
        raise rc.InvalidParameterError("--resume needs --out DIR (the results directory whose finished points are "
                                       "reused)")


def add_long_run_options(p: argparse.ArgumentParser) -> None:
    """``--yes`` and ``--time-limit``: the shared rule for runs estimated beyond :data:`LONG_RUN_SECONDS`.

    Every command with a run-time estimate prints it on stderr before it starts (terminal or not),
    and refuses an estimate above the limit (default an hour) unless asked.
    """
    p.add_argument("--time-limit", type=_positive_seconds, metavar="SECONDS",
                   help=f"accept runs estimated up to SECONDS (default {LONG_RUN_SECONDS:g}); a longer estimate is "
                   "refused before the run starts")
    p.add_argument("--yes", action="store_true", help="run even when the estimated run time exceeds the limit")


def _positive_seconds(text: str) -> float:
    value = _number("--time-limit")(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"--time-limit must be a positive number of seconds, got {text!r}")
    return value


def run_time_limit(args: argparse.Namespace) -> float | None:
    """The estimate a run may have: none with ``--yes``, else ``--time-limit``, else :data:`LONG_RUN_SECONDS`."""
    if getattr(args, "yes", False):
        return None
    limit = getattr(args, "time_limit", None)
    return LONG_RUN_SECONDS if limit is None else float(limit)


def estimate_gate(args: argparse.Namespace, what: str) -> Callable[[str, float], None]:
    """A callback for a plan: the estimate line to stderr (every run), then the long-run rule.

    Examples
    --------
    >>> gate = estimate_gate(argparse.Namespace(yes=False, time_limit=None), "simulate")
    >>> gate("simulate: ...; estimated run time about 5 s", 5.0)  # doctest: +SKIP
    """
    limit = run_time_limit(args)

    def gate(line: str, seconds: float) -> None:
        check_run_time(what, seconds, limit)  # a refusal is one error line, which carries the estimate
        sys.stderr.write(f"netdesign: {line}\n")
        sys.stderr.flush()

    return gate


def write_output(path: str, what: str, action) -> None:
    """Run ``action(path)`` after creating missing directories; an OSError is one line naming ``what``."""
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)  # like --plot, --out creates missing directories
        action(path)
    except OSError as exc:
        raise rc.InvalidParameterError(f"{what}: cannot write {path!r}: {exc.strerror or exc}") from None


#: Rows of the designed weights a text report shows (the rest: ``--out FILE.csv``).
_MAX_WEIGHT_ROWS = 40


def weight_lines(edges: list[tuple[int, int, float]]) -> list[str]:
    """The designed weights as a table, cut at ``_MAX_WEIGHT_ROWS`` rows."""
    lines = [table(["u", "v", "weight"], [[u, v, w] for u, v, w in edges[:_MAX_WEIGHT_ROWS]])]
    if len(edges) > _MAX_WEIGHT_ROWS:
        lines.append(f"... {len(edges) - _MAX_WEIGHT_ROWS} more edges (write them all with --out FILE.csv)")
    return lines
