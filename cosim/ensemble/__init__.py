"""Ensembles of runs on Dask: spec, runner, store, statistics and report."""
