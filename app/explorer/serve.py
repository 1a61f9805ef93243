"""The explorer as a Panel script: ``panel serve app/explorer/serve.py``.

Everything lives in importable modules: Panel clears a served script's globals when a session
ends, and a worker still running code defined here would crash (explorer-notes.md).
"""
import sys
from pathlib import Path

try:
    import app.explorer  # noqa: F401  (installed, or run from the repository root)
except ImportError:  # `panel serve` puts this file's folder on sys.path, not the repository's
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.explorer.page import create_app  # noqa: E402

create_app().servable(title="pairflow explorer")
