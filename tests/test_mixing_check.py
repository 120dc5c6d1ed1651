"""scripts/mixing_check.py: the decay fit of the difference of two Monte Carlo starts."""
import numpy as np

from problems import load_script


def test_decay_fit_recovers_the_rate_of_a_noisy_exponential_and_ignores_the_noise_floor():
    mc = load_script("mixing_check")
    rng = np.random.default_rng(7)
    t = np.arange(0, 4000, 50.0)
    T = 800.0
    se = np.full(t.shape, 2e-3)
    d = 0.4 * np.exp(-t / T) + se * rng.standard_normal(t.size)
    slope, err, n = mc.decay_fit(t, d, se)
    assert abs(-1 / slope - T) < 4 * err / slope**2 + 0.03 * T, (-1 / slope, err)
    assert n < t.size and n > 10                        # the tail below NOISE_Z standard errors is left out
    assert mc.decay_fit(t, se * rng.standard_normal(t.size), se) is None   # noise alone: no fit
