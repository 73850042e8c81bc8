"""Results of a study on disk: Parquet parts written as tasks finish, the study file, a manifest.

Layout of a results directory::

    DIR/study.toml          the study file as written
    DIR/manifest.json       package and code version, study hash, point keys, counts by status
    DIR/parts/*.parquet     one file per batch of finished rows (merged on read)

Every part is written to a temporary name and renamed, so a killed run never leaves a
half-written part; a killed run loses at most the tasks that were in flight. Reading
merges the parts and keeps the last row written for each key (a point re-run by
``--resume`` after a lost worker supersedes its failed row). A finished run compacts its
parts into one file.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import risk_core as rc
from netdesign.study.grid import code_version, package_version
from netdesign.study.spec import Study
from netdesign.study.task import COLUMNS, RETRY_ON_RESUME

__all__ = ["SCHEMA", "ResultStore", "load_study", "read_parts"]

_ARROW = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_()}
#: The Arrow schema of every part (the columns of :data:`netdesign.study.task.COLUMNS`).
SCHEMA = pa.schema([(k, _ARROW[t]) for k, t in COLUMNS.items()])
_PANDAS = {pa.string(): pd.StringDtype(), pa.int64(): pd.Int64Dtype(), pa.float64(): pd.Float64Dtype(),
           pa.bool_(): pd.BooleanDtype()}


def _to_frame(table: pa.Table) -> pd.DataFrame:
    """Nullable pandas dtypes: a missing value is ``<NA>``, never NaN."""
    return table.to_pandas(types_mapper=_PANDAS.get)


def rows_to_table(rows: list[dict[str, Any]]) -> pa.Table:
    """Rows (dicts with the keys of COLUMNS) as an Arrow table of :data:`SCHEMA`."""
    return pa.Table.from_pylist([{k: r.get(k) for k in COLUMNS} for r in rows], schema=SCHEMA)


def frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Rows as a DataFrame with the study columns and nullable dtypes."""
    return _to_frame(rows_to_table(rows))


def _conform(table: pa.Table) -> pa.Table:
    """A part in the current schema: columns added since it was written are null, unknown ones dropped."""
    for name in SCHEMA.names:
        if name not in table.column_names:
            table = table.append_column(name, pa.nulls(len(table), SCHEMA.field(name).type))
    return table.select(SCHEMA.names).cast(SCHEMA)


def read_parts(directory: str | Path) -> pd.DataFrame:
    """Every row in ``DIR/parts``, merged, the last written row per key (empty frame if none)."""
    parts = sorted((Path(directory) / "parts").glob("*.parquet"))
    tables = []
    for f in parts:
        try:
            tables.append(_conform(pq.read_table(f)))
        except (OSError, pa.ArrowInvalid, pa.ArrowTypeError) as exc:
            raise rc.InvalidParameterError(f"results directory {str(directory)!r}: unreadable part {f.name}: {exc}") \
                from None
    if not tables:
        return _to_frame(SCHEMA.empty_table())
    df = _to_frame(pa.concat_tables(tables))
    return df.drop_duplicates("key", keep="last").reset_index(drop=True)


def load_study(directory: str | Path, *, all_rows: bool = False) -> pd.DataFrame:
    """The results of a study directory as a tidy DataFrame (one row per point).

    Parameters
    ----------
    directory : str or Path
        A directory written by :func:`netdesign.run_study` / ``netdesign study --out``.
    all_rows : bool, default False
        Also rows of points that are not in the directory's current study (left by an
        earlier study resumed into the same directory with another grid).

    Returns
    -------
    pandas.DataFrame
        Nullable dtypes (``<NA>`` where a value does not apply), in grid order.

    Raises
    ------
    InvalidParameterError
        ``directory`` is not a study results directory (no ``manifest.json``), or a part is unreadable.

    Examples
    --------
    A two-point study written to a temporary directory and read back: the same table as
    :func:`netdesign.run_study` returned, with the closed form ``lambda_2 = 2 B / (n - 1)`` of the
    complete graph:

    >>> import tempfile
    >>> from netdesign import run_study
    >>> study = {"name": "doc", "design": {"candidates": "complete:5", "objective": "lambda2"},
    ...          "sweep": {"budget": [2.0, 4.0]}}
    >>> with tempfile.TemporaryDirectory() as out:
    ...     df = run_study(study, workers=1, out=out)
    ...     back = load_study(out)
    >>> [round(float(x), 6) for x in back["lambda2"]], list(back["status"])
    ([1.0, 2.0], ['optimal', 'optimal'])
    >>> back.equals(df)
    True
    """
    d = Path(rc._validation.check_path("directory", directory))
    if not (d / "manifest.json").is_file():
        raise rc.InvalidParameterError(f"{_shown(d)!r} is not a study results directory (no manifest.json)")
    keys = _own_manifest(d).get("keys", [])
    df = read_parts(d)
    if all_rows:
        return df
    order = {k: i for i, k in enumerate(keys)}
    df = df[df["key"].isin(order)]
    return df.iloc[df["key"].map(order).argsort()].reset_index(drop=True)


class ResultStore:
    """Append-only Parquet store of one study's rows.

    Parameters
    ----------
    directory : str or Path
    study : Study
    resume : bool
        Allow a directory that holds another study's results (its finished points are reused
        where the keys match). A rerun of the same study always reuses finished points.

    Raises
    ------
    InvalidParameterError
        The directory holds another study's results and ``resume`` is false, or it cannot be
        written.
    """

    def __init__(self, directory: str | Path, study: Study, *, resume: bool = False) -> None:
        self.directory = Path(directory)
        self.study = study
        old = _own_manifest(self.directory)
        if old is not None and old.get("study_hash") != study.hash and not resume:
            raise rc.InvalidParameterError(
                f"--out {_shown(self.directory)!r} holds the results of another study ({old.get('name')!r}, hash "
                f"{old.get('study_hash')}); pass --resume to reuse its finished points, or choose another --out")
        try:
            (self.directory / "parts").mkdir(parents=True, exist_ok=True)
            (self.directory / "study.toml").write_text(study.text or _toml_comment(study), encoding="utf-8")
        except OSError as exc:
            raise rc.InvalidParameterError(f"--out: cannot write {str(self.directory)!r}: {exc.strerror or exc}") \
                from None
        self._seq = 0
        self.previous = read_parts(self.directory)
        self.write_manifest(complete=False)

    def done(self) -> pd.DataFrame:
        """Rows already finished (statuses other than :data:`RETRY_ON_RESUME`) of this study's points."""
        df = self.previous
        keep = df["key"].isin(set(self.study.keys)) & ~df["status"].isin(RETRY_ON_RESUME)
        return df[keep].reset_index(drop=True)

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write one batch of rows as a new part (atomically)."""
        if not rows:
            return None
        self._seq += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:06d}.parquet"
        final = self.directory / "parts" / name
        _atomically(final, final.with_suffix(".tmp"), lambda tmp: pq.write_table(rows_to_table(rows), tmp))
        return final

    def compact(self) -> None:
        """Merge every part into one file (the merged file is written before the old ones go)."""
        parts = sorted((self.directory / "parts").glob("*.parquet"))
        if len(parts) < 2:
            return
        df = read_parts(self.directory)
        table = pa.Table.from_pandas(df, schema=SCHEMA, preserve_index=False)
        self._seq += 1
        final = self.directory / "parts" / f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:06d}.parquet"
        _atomically(final, final.with_suffix(".tmp"), lambda tmp: pq.write_table(table, tmp))
        for f in parts:
            f.unlink(missing_ok=True)

    def write_manifest(self, *, complete: bool, counts: dict[str, int] | None = None) -> None:
        """Write ``manifest.json`` (version, study hash, point keys, counts by status)."""
        if counts is None:
            df = self.previous
            counts = dict(Counter(df.loc[df["key"].isin(set(self.study.keys)), "status"].astype(str)))
        data = {"format": MANIFEST_FORMAT, "name": self.study.name, "study_hash": self.study.hash,
                "version": package_version(), "code_version": code_version(), "points": len(self.study), "complete": complete, "counts": dict(sorted(counts.items())),
                "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "keys": list(self.study.keys)}
        _atomically(self.directory / "manifest.json", self.directory / "manifest.json.tmp",
                    lambda tmp: tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8"))


#: Marks a manifest written by netdesign (older manifests are recognised by their keys).
MANIFEST_FORMAT = "netdesign-study-results"


def _shown(path: Path) -> str:
    return os.path.normpath(str(path))


def _own_manifest(directory: Path) -> dict | None:
    """The manifest of a netdesign results directory; None for a new (or empty) one.

    Refuses, before anything is written, a directory whose ``manifest.json`` or ``study.toml``
    were not written by netdesign: another program's files are never overwritten.
    """
    manifest = directory / "manifest.json"
    if not manifest.exists():
        if (directory / "study.toml").exists():
            raise rc.InvalidParameterError(
                f"--out {_shown(directory)!r} holds a study.toml but no manifest.json, so it is not a netdesign "
                "results directory; choose another --out (nothing was written)")
        return None
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        data = None
    ours = isinstance(data, dict) and (data.get("format") == MANIFEST_FORMAT or (
        isinstance(data.get("study_hash"), str) and isinstance(data.get("keys"), list) and "name" in data))
    if not ours:
        raise rc.InvalidParameterError(
            f"--out {_shown(directory)!r} holds a manifest.json that netdesign did not write, so it is not a "
            "netdesign results directory (--resume does not change that); choose another --out (nothing was written)")
    return data


def _toml_comment(study: Study) -> str:
    return f"# study {study.name!r} given as a Python dict; its {len(study)} points are in manifest.json\n" \
           f"name = {json.dumps(study.name)}\n"


def _atomically(final: Path, tmp: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)``, then rename it to ``final``; an interruption (SIGTERM is a KeyboardInterrupt in a study)
    or an error removes the half-written ``tmp`` (a killed study left one behind now and then)."""
    try:
        write(tmp)
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
