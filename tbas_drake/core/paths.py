"""Where the package's data lives: models/ holds the arm, the tools, the
scenarios and the default associative memory."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
