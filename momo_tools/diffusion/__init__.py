"""Noise schedules, DDIM sampling and inversion, classifier-free guidance."""
