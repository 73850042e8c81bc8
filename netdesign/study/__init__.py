"""Design studies: a STUDY.toml grid of points, one Dask task per point, tidy Parquet results.

:mod:`~netdesign.study.spec` (validate STUDY.toml) -> :mod:`~netdesign.study.grid` (axes ->
points and keys) -> :mod:`~netdesign.study.task` (one point -> one row) ->
:mod:`~netdesign.study.engine` (Dask, progress) -> :mod:`~netdesign.study.store` (Parquet,
manifest, resume); :mod:`~netdesign.study.budgets` is the one-axis study of ``netdesign budgets``.
The names are loaded on first use (pandas, pyarrow and Dask are imported only then).
"""

__all__ = ["Study", "load_study", "load_study_file", "parse_study", "run_study"]

_WHERE = {"Study": "spec", "load_study_file": "spec", "parse_study": "spec", "load_study": "store",
          "run_study": "engine"}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f"netdesign.study.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
