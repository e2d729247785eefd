"""Where the package's data lives: models/ holds the arm, the tools, the
scenarios and the default associative memory."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
# The associative memory `tbas run` loads unless told otherwise (made by
# `make memory`).
DEFAULT_MEMORY = MODELS_DIR / "memory" / "default_memory.json"
