"""DDIM sampling and inversion, classifier-free guidance, and predictors built by wrapping the denoiser."""
