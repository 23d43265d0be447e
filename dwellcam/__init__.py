"""dwellcam: learning surgical camera viewpoints from demonstrations (see README)."""

__version__ = "0.1.0"
