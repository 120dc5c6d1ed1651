"""The paper end to end: every figure of Sects. 3, 6 and 7, the landscape map over (δ, ε), REPORT.md.

Three separate steps, each reading only what the previous one saved under ``out``:

1. ``compute_paper`` writes result directories (``io.save_result`` / sweep point files), reusing every finished one:

   ======================  =====================================================================================
   deterministic/          orbit searches (``orbits.find_orbits``) for Figs. 3-4 (plotted by ``viz.dynamics``)
   pi_fig6, pi_fig9        PI runs (``density.pathint.run_pi``, eqs. 12-18) from the Fig. 6 and the Fig. 9 start, snapshots
                           every half period (Figs. 6, 7, 9, animations)
   pi_fig6_long, ..._long  the same starts over ``long_periods`` (Fig. 10), checkpointed and resumable
   mc_fig6                 Monte Carlo (``ensemble.montecarlo.run_mc``) from the Fig. 6 start on the PI grid (Fig. 8)
   landscape/              a (δ, ε) sweep of the 'stationary' job (``sweep.stationary_job``: dominant eigenvector of
                           the one-period PI operator) through a local Dask cluster; Figs. 11, 12 and the maps
   lambda_bspline/, ...    λ sweeps of the same job with B-spline and bilinear interpolation (the noise check)
   landscape_orbits.json   stable deterministic orbits P(m, n+, n−), m <= ``orbit_max_period``, at every map point
   flux_check.json         impact rates of stationary PDFs (probability flux across ±β, ``metrics.impact_rates``)
                           against crossing counts of Monte Carlo paths sampled from those PDFs
   ======================  =====================================================================================

2. ``plot_paper`` draws the PNG figures (colour bars with values) and the PDF-evolution animations.
3. ``write_report`` writes ``REPORT.md``: each figure beside what the paper says of it, the tables of Figs. 11-12,
   the λ verdict and the δ/ε design-advice test, all numbers read from the saved results.

Configurations (``CONFIGS``): 'full' (256x128 cells, Δt = 0.25, 3000-period runs, a 5x5 map; about 40-60 min on 2
shared CPU cores), 'quick' (96x48, about 90 s on 2 cores; coarse: the numbers are not converged) and 'tiny' (the smoke
test). Δt = 0.25 (K = 4 steps per period) for every PI computation, as measured best for ε > 0 (few long steps: fewer
interpolations per relaxation time, README 'Numerics'); the flow map is the exact one, the interpolation the cubic B-spline unless stated.
Modules: ``config`` (PaperConfig, CONFIGS, constants), ``compute`` (step 1), ``figures`` (step 2), ``report``
(step 3), ``data`` (reading saved runs back), ``landscape`` (regimes, Sect. 8 advice, exact ε = 0 masses),
``runner`` (``make_paper``, ``curate``).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950.
Section and figure numbers above are the paper's.
"""
from taichi_gear.ensemble.crossings import mc_crossing_rates, sample_pdf
from taichi_gear.paper.compute import compute_paper
from taichi_gear.paper.config import CONFIGS, CURATED_DIR, CURATED_MAX_BYTES, DEFAULT_OUT, PaperConfig
from taichi_gear.paper.data import unreliable
from taichi_gear.paper.figures import plot_paper
from taichi_gear.paper.landscape import (REGIME_CODES, design_advice, exact_eps0_masses, orbit_labels, regime_code,
                                         theta_peaks)
from taichi_gear.paper.report import write_report
from taichi_gear.paper.runner import curate, make_paper

__all__ = ["PaperConfig", "CONFIGS", "compute_paper", "unreliable", "plot_paper", "write_report", "make_paper", "curate",
           "mc_crossing_rates", "theta_peaks", "exact_eps0_masses", "sample_pdf", "design_advice", "regime_code",
           "orbit_labels", "REGIME_CODES", "DEFAULT_OUT", "CURATED_DIR", "CURATED_MAX_BYTES"]
