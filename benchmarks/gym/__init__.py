"""The Gymnasium environments' figures of ``quadcosim bench`` (benchmarks/gym/steps.py)."""
