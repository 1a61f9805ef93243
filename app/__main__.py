"""``python -m app …``: the same as the ``pairflow`` command."""
from app.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
