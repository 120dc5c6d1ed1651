"""Plain-numpy twins of the Taichi kernels in ``taichi_gear.kernels``; tests compare one against the other.

One module per kernel module: ``reference.flow`` (exact flow map), ``reference.rk4`` (RK4 with switch location,
the k(t) flow), ``reference.regions`` (what both share), ``reference.det`` (trajectory ensembles, basins),
``reference.pi`` (path-integration step), ``reference.mc`` (Monte Carlo step), ``reference.mc_tab`` (table stepper).
Readable and vectorised, not fast.
"""
