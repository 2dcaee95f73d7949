"""Benchmark metrics of motion transfer (the paper's, made precise in DESIGN.md) and baselines."""
