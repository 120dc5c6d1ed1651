"""Measured run times that help texts, the demo and the README quote: the one source for each timing claim.

``scripts/time_demo.py`` measures the demo (``/usr/bin/time -v``: user + system CPU seconds and wall time) and
rewrites the ``MEASURED`` entries it ran; the others were measured as their ``how`` says. ``claim(name)`` is
the phrase the help texts print.
"""
from __future__ import annotations

# name -> dict(cpu_s=user+sys CPU seconds, wall_s=wall seconds, cores=cores of the machine, how=command/script)
MEASURED = {
    # --- written by scripts/time_demo.py (do not edit by hand) ---
    "demo": dict(cpu_s=None, wall_s=None, cores=2, how="scripts/time_demo.py: /usr/bin/time -v taichi-gear demo"),
    "demo --quick": dict(cpu_s=None, wall_s=None, cores=2,
                         how="scripts/time_demo.py: /usr/bin/time -v taichi-gear demo --quick"),
    # --- end of scripts/time_demo.py entries ---
}

DEMO_CPU_BUDGET_S = 240      # the demo is designed to stay within this many CPU seconds on 2 cores
QUICK_WALL_BUDGET_S = 60     # demo --quick: under a minute of wall time on 2 idle cores


def claim(name: str) -> str:
    """'about 180 CPU-seconds (95 s wall on 2 cores)': the measured time of ``name`` in words."""
    m = MEASURED.get(name)
    if not m or m.get("cpu_s") is None:
        return "not measured yet"
    wall = f", {m['wall_s']:.0f} s wall" if m.get("wall_s") else ""
    return f"about {m['cpu_s']:.0f} CPU-seconds on {m['cores']} cores{wall} (measured by {m['how'].split(':')[0]})"
