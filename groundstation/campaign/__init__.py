"""Campaigns: Monte Carlo runs and parameter sweeps of a scenario on Dask (``gcs campaign``).

spec.py (the spec file, checked whole), keys.py (the scenario's dotted keys), draws.py (the
distributions and the per-run seeds), runner.py (one run on a worker: its scenario, its flight,
its row), engine.py (Dask: a local cluster or an existing one), store.py (rows stored as they
finish; resumption), results.py (runs.parquet, runs.csv, summary.md), plots.py, command.py
(the command). docs/campaigns.md has the spec reference and the columns.
"""
