"""``cosmos sweep``: a program's variants (LET and POINT values over ranges) on a Dask cluster.

The pieces, in the order the data flows: :mod:`~cosmos.sweep.variants` reads the ``--set``
options and binds them to the program's definitions (the variants' texts);
:mod:`~cosmos.sweep.runner` runs them on the cluster's workers, each with one
:class:`cosmos.verify.Verifier`, and gathers their outcomes as they finish;
:mod:`~cosmos.sweep.results` makes the rows, writes them (Parquet, CSV) and sums them up;
:mod:`~cosmos.sweep.plot` draws a results file's pass/fail map; :mod:`~cosmos.sweep.command`
is the subcommand. Nothing here imports Dask until a sweep runs.
"""

from cosmos.sweep.variants import MAX_VARIANTS, Component, Setting, Sweep, SweepError, parse_setting

__all__ = ["MAX_VARIANTS", "Component", "Setting", "Sweep", "SweepError", "parse_setting"]
