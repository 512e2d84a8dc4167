"""Benchmarks of quadcosim: scripts that print figures, and the peers they compare against."""
