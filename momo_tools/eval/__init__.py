"""Metrics of motion transfer (the paper's, each defined where it is computed), baselines and the T2M evaluator."""
