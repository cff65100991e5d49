"""Offline evaluation: tiltcan's estimators and classic peers on the scenario library (issue 10)."""
