"""pairflow: hydrodynamic pairing of vesicles and drops in Poiseuille flow between two walls.

Installed, the repository's top-level folders are this package's subpackages:

- :mod:`pairflow.solver` (``solver/``): the boundary-integral solver, bottom up: Green's
  functions, curves, potentials, membrane forces, particle kinds, the time stepper, runs,
  held-pair analysis, phase diagrams and the headless command line;
- :mod:`pairflow.app` (``app/``): the Panel explorer and the ``pairflow`` command;
- :mod:`pairflow.static` (``static/``): the precomputed phase diagrams the explorer shows.

``python -m pairflow`` and the ``pairflow`` command are the same entry point.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pairflow")
except PackageNotFoundError:  # imported from a tree that was never installed
    __version__ = "0+unknown"


def explore(scene=None, **kwargs):
    """The explorer in a Jupyter notebook (after ``pn.extension()``): see
    :func:`pairflow.app.explorer.notebook.explore`; imported on first use, so that ``import
    pairflow`` stays light."""
    from pairflow.app.explorer.notebook import explore as _explore

    return _explore(scene, **kwargs)
