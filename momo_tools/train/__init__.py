"""Training the denoiser on a HumanML3D-layout folder (`momo train`)."""
