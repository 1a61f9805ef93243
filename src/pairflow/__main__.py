"""``python -m pairflow …``: the same as the ``pairflow`` command."""
from pairflow.app.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
