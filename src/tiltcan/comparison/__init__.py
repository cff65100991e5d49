"""Comparison with classic peers on the scenario library (issue 10): peers.py, run.py."""
