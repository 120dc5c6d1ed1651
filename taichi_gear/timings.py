"""Measured run times that help texts, the demo and the README quote: the one source for each timing claim.

``scripts/time_demo.py`` measures the demo (``/usr/bin/time -v``: user + system CPU seconds and wall time) and
rewrites the ``MEASURED`` entries it ran; the others were measured as their ``how`` says. ``claim(name)`` is
the phrase the help texts print.
"""
from __future__ import annotations

# name -> dict(cpu_s=user+sys CPU seconds, wall_s=wall seconds, cores=cores of the machine, how=command/script)
MEASURED = {
    # --- written by scripts/time_demo.py (do not edit by hand) ---
    'demo': dict(cpu_s=29, wall_s=28, cores=2, load=2.4, status='ok',
         how="scripts/time_demo.py: /usr/bin/time -v taichi-gear demo"),
    'demo --quick': dict(cpu_s=10, wall_s=10, cores=2, load=2.5, status='warning',
         how="scripts/time_demo.py: /usr/bin/time -v taichi-gear demo --quick"),
    # --- end of scripts/time_demo.py entries ---
    # earlier measurements quoted by the README (wall time of single runs on the 2 shared cores of the project)
    "paper": dict(cpu_s=None, wall_s=33 * 60, cores=2, how="taichi-gear paper (full run, 2 loaded cores)"),
    "paper --quick": dict(cpu_s=None, wall_s=90, cores=2, how="taichi-gear paper --quick"),
    "figures": dict(cpu_s=None, wall_s=6.5 * 60, cores=2, how="taichi-gear figures"),
    "figures --quick": dict(cpu_s=None, wall_s=60, cores=2, how="taichi-gear figures --quick (under a minute)"),
}

DEMO_CPU_BUDGET_S = 240      # the demo is designed to stay within this many CPU seconds on 2 cores
QUICK_WALL_BUDGET_S = 60     # demo --quick: under a minute of wall time on 2 idle cores


def _wall(s: float) -> str:
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min"


def claim(name: str) -> str:
    """'230 CPU-seconds, 22 min wall on 2 cores at load 12': the recorded time of ``name`` in words (the wall time
    depends on what else the machine ran; the load average at the start is recorded beside it)."""
    m = MEASURED.get(name)
    if not m or (m.get("cpu_s") is None and m.get("wall_s") is None):
        return "not measured yet"
    if m.get("cpu_s") is None:
        return f"about {_wall(m['wall_s'])} wall on {m['cores']} cores"
    wall = f", {_wall(m['wall_s'])} wall" if m.get("wall_s") else ""
    load = f" at load {m['load']:.0f}" if m.get("load") else ""
    return f"{m['cpu_s']:.0f} CPU-seconds{wall} on {m['cores']} cores{load}"
