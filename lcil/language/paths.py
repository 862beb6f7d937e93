"""Where the language data that ``lcil setup`` builds lives.

Inside the virtual environment (``<venv>/share/lcil``) by default: owned by the
project, rebuilt with the environment, never committed, never in a temporary
folder. ``LCIL_DATA`` overrides it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def data_dir() -> Path:
    return Path(os.environ.get("LCIL_DATA") or Path(sys.prefix) / "share" / "lcil")


def nltk_data_dir() -> Path:
    return data_dir() / "nltk_data"


def vectors_path() -> Path:
    return data_dir() / "glove-6B-50d-lcil.npz"
