"""Plain-numpy twins of the Taichi kernels in ``taichi_gear.kernels``; tests compare one against the other.

One module per kernel module: ``reference.flow`` (flow maps), ``reference.det`` (trajectory ensembles, basins), ``reference.pi`` (path-integration
step), ``reference.mc`` (Monte Carlo step). Readable and vectorised, not fast.
"""
