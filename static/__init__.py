"""Precomputed phase diagrams (``phase_diagram_<kind>_Ca<Ca>.json``) that the explorer shows at
once; installed as the data package :mod:`pairflow.static` (see README.md here)."""
