"""The MDM/MoMo denoiser, attention processors, text encoders, the noise schedule and model files (torch)."""
