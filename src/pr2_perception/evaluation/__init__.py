"""Scoring against the simulator's ground truth (tests, benchmarks, `make demo`): never imported by the perception
or manipulation path (test/unit/test_architecture.py)."""
