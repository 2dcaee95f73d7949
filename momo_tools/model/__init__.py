"""The MDM/MoMo denoiser, attention processors, text encoders and checkpoint loading (torch)."""
