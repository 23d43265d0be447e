"""Model files (SDFormat, YAML, scenarios) shipped as package data; see `model_path`."""

from importlib.resources import files
from pathlib import Path


def model_path(relative: str) -> Path:
    """Returns the absolute path of a file inside the shipped models/ folder."""
    path = Path(str(files(__name__) / relative))
    if not path.exists():
        raise FileNotFoundError(f"no model file '{relative}' in {path.parent}")
    return path
