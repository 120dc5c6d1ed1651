"""What the exact flow map (``kernels.flow``) and the RK4 scheme (``kernels.rk4``) share, as ``@ti.func``: the
derived constants K = consts(β, δ, ε, κ), the start-region rule on Θ = ±β and the forward-time counting of entries
(twins of ``taichi_gear.reference.regions``; the conventions are in that module's docstring and in
``reference.flow``'s).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import math

import taichi as ti

from taichi_gear.kernels.elementary import vec2f64
from taichi_gear.numerics import FREE, H_CONTACT, H_FREE, LOWER, UPPER

__all__ = ["consts", "start_region", "entries", "KVec", "vec3f64", "vec4f64",
           "W2", "GAM", "DISC", "OFF", "AC", "BC", "AF", "BF", "AMPC", "AMPF", "HC", "HF", "WD", "KA", "KP"]

TWO_PI = 2.0 * math.pi
FOUR_PI = 4.0 * math.pi

vec3f64 = ti.types.vector(3, ti.f64)
vec4f64 = ti.types.vector(4, ti.f64)
# derived constants (reference.regions.Consts), one vector K = consts(β, δ, ε, κ); its entries by these indices
_NK = 15
KVec = ti.types.vector(_NK, ti.f64)
W2, GAM, DISC, OFF, AC, BC, AF, BF, AMPC, AMPF, HC, HF, WD, KA, KP = range(_NK)


@ti.func
def consts(beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64) -> KVec:
    om = TWO_PI
    w2 = 2.0 * kappa
    gam = 0.5 * delta
    disc = gam * gam - w2
    off = FOUR_PI * delta / w2
    dw = w2 - om * om
    dres = dw * dw + (delta * om) ** 2
    if dres <= 0.0:
        dres = 1.0
    ac = eps * dw / dres
    bc = eps * delta * om / dres
    df = om * om + delta * delta
    af = eps * delta / df
    bf = eps * om / df
    hf = H_FREE / ti.max(1.0, delta)
    wd = ti.sqrt(ti.abs(disc))
    return KVec([w2, gam, disc, off, ac, bc, af, bf, ti.sqrt(ac * ac + bc * bc), ti.sqrt(af * af + bf * bf),
               H_CONTACT / ti.sqrt(w2), hf, wd, 0.0, 0.0])


@ti.func
def start_region(th: ti.f64, ph: ti.f64, tau: ti.f64, sgn: ti.f64,
                 beta: ti.f64, delta: ti.f64, eps: ti.f64) -> ti.i32:
    d = ph * sgn
    reg = FREE
    if th > beta:
        reg = UPPER
    elif th < -beta:
        reg = LOWER
    elif ti.abs(th) == beta:     # on the boundary: where it moves to (the acceleration only here: one cos)
        acc = FOUR_PI * delta - delta * ph + eps * ti.cos(TWO_PI * tau)
        if th == beta:
            up_on = (d > 0.0) if d != 0.0 else (acc > 0.0)
            if up_on:
                reg = UPPER
        else:
            lo_on = (d < 0.0) if d != 0.0 else (acc < 0.0)
            if lo_on:
                reg = LOWER
    return reg


@ti.func
def entries(sgn: ti.f64, r_from: ti.i32, r_to: ti.i32) -> vec2f64:
    """(entries into Θ > β, entries into Θ < −β) of a crossing r_from -> r_to in the integration direction sgn,
    counted in forward time (reference.regions.entries): free -> contact forward, contact -> free backward."""
    npl = 0.0
    nmi = 0.0
    if sgn > 0.0:
        if r_from == FREE:
            npl = 1.0 if r_to == UPPER else 0.0
            nmi = 1.0 if r_to == LOWER else 0.0
    else:
        if r_to == FREE:
            npl = 1.0 if r_from == UPPER else 0.0
            nmi = 1.0 if r_from == LOWER else 0.0
    return vec2f64([npl, nmi])
