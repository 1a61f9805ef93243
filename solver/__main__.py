"""``python -m solver run …``: headless runs, the same as ``pairflow run`` (see :mod:`solver.cli`)."""
from solver.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
