"""Sweeps: expanding experiments into runs, scheduling and executing them."""
