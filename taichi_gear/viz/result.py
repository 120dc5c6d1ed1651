"""One figure of any result directory (PI, Monte Carlo or stationary; layout of ``io``): the PDF at a chosen time or
phase, both marginals, and the mass defect 1 − mass and the negative mass on the grid over time (a line of text where
the mass is flat to round-off). The title holds the result's status,
parameters and mass on the grid. Reads saved files only; never runs a kernel (``taichi-gear plot``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_gear.io import read_result
from taichi_gear.params import ParamError
from taichi_gear.viz.animation import params_text
from taichi_gear.viz.pdf import DEFAULT_CMAP, draw_pdf, negative_summary, pyplot

__all__ = ["pick_pdf", "result_figure", "mass_history", "mass_panel", "MASS_ROUNDOFF"]

KIND_NAMES = {"pi": "path integration", "mc": "Monte Carlo", "stationary": "stationary periodic PDF"}
MASS_ROUNDOFF = 1e-10   # a mass series that varies less than this is flat: written as a number, not plotted


def _kind(arrays, meta) -> str:
    k = str(meta.get("kind", ""))
    if k in KIND_NAMES:
        return k
    return "stationary" if "phases" in arrays else "mc" if "paths" in arrays else "pi"


def pick_pdf(arrays, meta, *, time=None, snapshot=None, mean=False):
    """(pdf (Nθ, NΦ), description) of the result at the requested moment.

    time : a snapshot time of PI/MC (the nearest snapshot is taken and named), or the phase t mod 1 of a
    stationary result; snapshot : an index into the snapshots (or the phases of a stationary result), negative
    from the end; mean : the period average. Without any of them: the final PDF (phase 0 for a stationary one).
    """
    kind = _kind(arrays, meta)
    given = [n for n, v in (("--time", time), ("--snapshot", snapshot), ("--mean", mean or None)) if v is not None]
    if len(given) > 1:
        raise ParamError(f"{given[0]} and {given[1]} both choose the PDF; allowed: one of them")
    if mean:
        return arrays["pdf_mean"], "period average" + (" of the last period" if kind != "stationary" else "")
    if kind == "stationary":
        ph = arrays.get("phases")
        K = len(ph) if ph is not None else 1
        if time is not None or snapshot is not None:
            if ph is None:
                raise ParamError("this stationary result holds no phases; allowed: `mean` or no choice (phase 0)")
            # phases[j] is the PDF after step j + 1 of the period, i.e. at phase (j + 1)/K mod 1
            if time is not None:
                j = (int(round(float(time) * K)) - 1) % K
            else:
                j = int(snapshot)
                if not -K <= j < K:
                    raise ParamError(f"`snapshot` = {snapshot}: the result has {K} phases; allowed: {-K}..{K - 1}")
                j %= K
            return ph[j], f"phase {((j + 1) / K) % 1:.3g} of the period"
        return arrays["pdf"], "phase 0 of the period"
    snaps, times = arrays.get("snapshots"), arrays.get("snapshot_times")
    if time is not None or snapshot is not None:
        if snaps is None or len(snaps) == 0:
            raise ParamError("the result holds no snapshots; allowed: `mean` or no choice (the final PDF)")
        if time is not None:
            t = float(time)
            lo, hi = float(np.min(times)), float(np.max(times))
            if not lo - 1e-9 <= t <= hi + 1e-9:
                raise ParamError(f"`time` = {time}: the snapshots span t = {lo:g}..{hi:g}; allowed: a time in that span")
            i = int(np.argmin(np.abs(times - t)))
        else:
            i = int(snapshot)
            if not -len(snaps) <= i < len(snaps):
                raise ParamError(f"`snapshot` = {snapshot}: the result has {len(snaps)} snapshots; "
                                 f"allowed: {-len(snaps)}..{len(snaps) - 1}")
        return snaps[i], f"t = {float(times[i]):.4g} periods (snapshot {i % len(snaps)})"
    t_end = meta.get("periods")
    return arrays["pdf"], f"final, t = {t_end} periods" if t_end is not None else "final"


def mass_history(arrays, meta, cell_area):
    """(t, mass on grid, negative mass) over the run: per step for PI, per snapshot for Monte Carlo, per phase of
    one period for a stationary result."""
    kind = _kind(arrays, meta)
    if kind == "pi" and "mass" in arrays and "step_times" in arrays:
        neg = arrays["neg_mass"] if "neg_mass" in arrays else np.zeros_like(arrays["mass"])
        return np.asarray(arrays["step_times"]), np.asarray(arrays["mass"]), np.asarray(neg)
    if kind == "stationary" and "phases" in arrays:
        ph = np.asarray(arrays["phases"])
        t = (np.arange(len(ph)) + 1) / len(ph)
        return t, ph.sum((1, 2)) * cell_area, -np.minimum(ph, 0).sum((1, 2)) * cell_area
    snaps = arrays.get("snapshots")
    if snaps is not None and len(snaps):
        s = np.asarray(snaps)
        return (np.asarray(arrays["snapshot_times"]), s.sum((1, 2)) * cell_area,
                -np.minimum(s, 0).sum((1, 2)) * cell_area)
    return np.array([]), np.array([]), np.array([])


def mass_panel(a, t, m, nm, kind):
    """The mass defect 1 − mass on the grid (and the negative mass) over the run or the period on ``a``; a line of
    text instead where the mass is flat to round-off (a stationary PDF, a Monte Carlo histogram), whose plot would
    show only the round-off about an offset."""
    over = "one period" if kind == "stationary" else "the run"
    if not t.size:
        a.text(0.5, 0.5, "no time series in this result", ha="center", va="center", transform=a.transAxes)
        a.set_axis_off()
        return "none"
    defect = 1.0 - np.asarray(m, dtype=float)
    flat = float(np.ptp(defect)) <= MASS_ROUNDOFF and float(np.max(np.abs(nm))) <= MASS_ROUNDOFF
    if flat:
        a.text(0.5, 0.5, f"mass on the grid {float(np.mean(m)):.10g} over {over}\n(it varies by "
               f"{float(np.ptp(defect)):.1g}: round-off); no negative mass", ha="center", va="center",
               transform=a.transAxes, fontsize=9)
        a.set_title(f"mass on the grid over {over}", fontsize=9)
        a.set_axis_off()
        return "flat"
    a.plot(t, defect, color="C0")
    a.set_xlabel("phase t mod 1" if kind == "stationary" else "t (periods)")
    a.set_ylabel("mass defect 1 − mass on the grid", color="C0")
    a.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useOffset=False)
    b = a.twinx()
    b.plot(t, nm, color="C3")
    b.set_ylabel("negative mass", color="C3")
    b.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useOffset=False)
    a.set_title(f"mass defect and negative mass over {over}", fontsize=9)
    return "defect"


def _status(meta) -> str:
    st = meta.get("status")
    if st is None:
        return "status not recorded"
    msg = str(meta.get("message", "") or "")
    return f"status {st}" + (f" ({msg[:80]}{'…' if len(msg) > 80 else ''})" if st != "ok" and msg else "")


def result_figure(result_dir, *, time=None, snapshot=None, mean=False, log=False, cmap=None):
    """(Figure, summary dict) for ``taichi-gear plot``; see the module docstring."""
    arrays, meta = read_result(result_dir)
    th, ph = np.asarray(arrays["theta"]), np.asarray(arrays["phi"])
    area = float((th[1] - th[0]) * (ph[1] - ph[0]))
    pdf, what = pick_pdf(arrays, meta, time=time, snapshot=snapshot, mean=mean)
    pdf = np.asarray(pdf, dtype=float)
    kind = _kind(arrays, meta)
    beta = float(meta.get("params", {}).get("beta", 0.0))
    neg = negative_summary(pdf, area)
    mass = float(pdf.sum() * area)
    plt = pyplot()
    fig, axs = plt.subplots(2, 2, figsize=(11, 8), layout="constrained")
    draw_pdf(axs[0, 0], th, ph, pdf, beta, log=log, cmap=cmap or DEFAULT_CMAP, title=what)
    mt, mp = pdf.sum(1) * (ph[1] - ph[0]), pdf.sum(0) * (th[1] - th[0])
    a = axs[0, 1]
    a.plot(th, mt, color="C0")
    for s, lab in ((-beta, "−β"), (beta, "+β")):
        a.axvline(s, color="k", lw=0.7, ls=":")
        a.text(s, 0.98, lab, transform=a.get_xaxis_transform(), ha="center", va="top", fontsize=8)
    a.axhline(0, color="0.6", lw=0.5)
    a.set_xlabel("Θ"); a.set_ylabel("p(Θ)"); a.set_title("marginal of Θ", fontsize=9)
    a.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))
    a = axs[1, 0]
    a.plot(ph, mp, color="C1")
    a.axhline(0, color="0.6", lw=0.5)
    a.set_xlabel("dΘ/dt"); a.set_ylabel("p(dΘ/dt)"); a.set_title("marginal of dΘ/dt", fontsize=9)
    a.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))
    panel = mass_panel(axs[1, 1], *mass_history(arrays, meta, area), kind)
    fig.suptitle(f"{KIND_NAMES[kind]}: {_status(meta)}; mass on grid {mass:.4f}\n"
                 f"{params_text(meta.get('params', {}))}", fontsize=10)
    summary = dict(kind=kind, what=what, status=meta.get("status"), mass=mass, mass_panel=panel, **neg)
    return fig, summary


def default_name(result_dir, *, time=None, snapshot=None, mean=False, log=False) -> Path:
    tag = ("mean" if mean else f"t{float(time):g}" if time is not None else
           f"snap{int(snapshot)}" if snapshot is not None else "final")
    return Path(result_dir) / f"plot_{tag}{'_log' if log else ''}.png"
