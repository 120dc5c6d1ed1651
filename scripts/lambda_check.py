"""The paper's noise-intensity check (Sect. 6.2: λ = 1e-4, 1e-5, 1e-6 "revealed only a marginal effect"), asked of
the numerical-diffusion diagnostic: is the effect of λ physics or interpolation?

For each λ and interpolation (bilinear, B-spline): Table 1, default box, 256x128, Δt = 0.05, exact flow; the Fig. 6
start stepped 20 periods, then r = (energy the interpolation adds per step) / (λ²Δt/2 that the noise injects),
measured on the actual flow (diagnostics.numerical_diffusion). r >> 1: the grid, not λ, sets the spreading.
Run time: about 1 min on 2 cores.  Command: python scripts/lambda_check.py [--quick]
"""
import sys

import numpy as np
from taichi_gear import backend
from taichi_gear.params import preset
from taichi_gear.grid import default_grid
from taichi_gear.initial import default_init
from taichi_gear.density.pathint import PIOperator
from taichi_gear.density.diagnostics import numerical_diffusion
QUICK = '--quick' in sys.argv   # smoke run: 48x24, 2 periods
SHAPE, PERIODS = ((48, 24), 2) if QUICK else ((256, 128), 20)
backend.init(None)
for lam in (1e-4, 1e-5, 1e-6):
    p = preset('table1').replace(lam=lam)
    g = default_grid(p, SHAPE)
    for interp in ('linear', 'bspline'):
        op = PIOperator(p, g, 0.05, interp, 'exact')
        x = default_init(p).pdf(g)
        for _ in range(PERIODS):
            x = op.period(x)
        d = numerical_diffusion(op, x, 0, warn=False)
        print(f"lam={lam:g} {interp:8s} box phi ±{g.phi_max:.3g} r={d['r']:.3g} pred_bilinear={d.get('r_pred_bilinear', float('nan')):.3g} noise width {lam*np.sqrt(0.05)/g.dphi:.3g} cells", flush=True)
