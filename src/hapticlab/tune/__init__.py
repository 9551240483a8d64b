"""Automatic tuning of an architecture's declared tunables (issue 11), with optuna."""
