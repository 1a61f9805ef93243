"""pairflow solver: 2D Stokes flow of soft particles between two no-slip walls.

Layers, bottom up:
- ``solver.greens``: Green's functions (free space, channel) as Numba kernels that know nothing of
  particles;
- ``solver.curve``: the geometry of a closed curve (spectral derivatives, normal, curvature, ...);
- ``solver.potentials``: single-layer velocity of force densities on many curves (self, near and
  far quadratures, dense operators and matrix-free products);
- ``solver.flow``: the imposed flow.
"""
