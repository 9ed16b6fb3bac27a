"""Robustness studies: grid and Monte-Carlo sweeps of flights on a Dask cluster.

* :mod:`.spec` — sweep files (TOML), validated completely, every variant included;
* :mod:`.run` — one Dask task per flight, ``results.csv`` and ``sweep.json`` streamed to disk;
* :mod:`.report` — per-parameter figures and the summary table (``summary.md``).

``slung-drake sweep FILE`` (:mod:`slung_drake.cli`) runs all three. May import
:mod:`slung_drake.report` (one flight's outputs), :mod:`slung_drake.simulation`,
:mod:`slung_drake.scenario` and every layer below; only the CLI imports it.
"""
