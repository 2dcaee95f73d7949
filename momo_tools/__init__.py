"""momo: zero-shot motion transfer with pre-trained motion diffusion models, as file-based commands."""

__version__ = "0.1.0"
