"""Benchmarks of the sensors and the estimator (docs/estimation.md)."""
