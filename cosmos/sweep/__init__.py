"""``cosmos sweep``: a program's variants (LET and POINT values over ranges) on a Dask cluster.

The pieces, in the order the data flows: :mod:`~cosmos.sweep.variants` reads the ``--set``
options and binds them to the program's definitions (the variants' texts);
:mod:`~cosmos.sweep.runner` runs them on the cluster's workers, each with one
:class:`cosmos.verify.Verifier`, and gathers their outcomes as they finish;
:mod:`~cosmos.sweep.results` makes the rows, writes them (Parquet, CSV) and sums them up;
:mod:`~cosmos.sweep.plot` draws a results file's pass/fail map; :mod:`~cosmos.sweep.command`
is the subcommand. Nothing here imports Dask until a sweep runs, and importing the package
imports nothing (``cosmos check``'s start-up builds the command line, ``sweep`` included,
and must not load numpy): the names below are loaded when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["MAX_VARIANTS", "Results", "Setting", "Sweep", "SweepError", "SweepRun",
           "parse_setting", "read_results", "run_sweep"]

_HOMES = {"MAX_VARIANTS": "variants", "Setting": "variants", "Sweep": "variants",
          "SweepError": "variants", "parse_setting": "variants", "Results": "results",
          "read_results": "results", "SweepRun": "runner", "run_sweep": "runner"}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'cosmos.sweep' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cosmos.sweep.{_HOMES[name]}"), name)
