"""Measure `taichi-gear demo` and `taichi-gear demo --quick` with /usr/bin/time -v and record the result in
taichi_gear/timings.py (the one source of the timing claims in the help texts and the README).

CPU time is user + system seconds of the whole process tree (Taichi's threads included); wall time depends on the
load of the machine and is recorded beside it together with the load average at the start. The script also checks
the demo's promise: exit code 0 and every part status ok.

Usage: python scripts/time_demo.py [--only demo|quick] [--no-record] [--out DIR]
Takes about as long as the two demos (a few minutes on 2 idle cores).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMINGS = ROOT / "taichi_gear" / "timings.py"
BEGIN = "    # --- written by scripts/time_demo.py (do not edit by hand) ---\n"
END = "    # --- end of scripts/time_demo.py entries ---\n"


def measure(argv, env):
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "taichi_gear.cli"] + argv
    load = os.getloadavg()[0]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    err = r.stderr

    def field(name):
        m = re.search(rf"{re.escape(name)}: (.+)", err)
        return m.group(1).strip() if m else None
    user, syst = float(field("User time (seconds)")), float(field("System time (seconds)"))
    wall_txt = field("Elapsed (wall clock) time (h:mm:ss or m:ss)")
    parts = [float(x) for x in wall_txt.split(":")]
    wall = sum(v * 60 ** i for i, v in enumerate(reversed(parts)))
    done = [ln for ln in r.stdout.splitlines() if " demo done in " in ln]
    return dict(rc=r.returncode, cpu_s=user + syst, wall_s=wall, load=load, done=done[-1] if done else "",
                stdout=r.stdout, stderr=err)


def record(entries):
    text = TIMINGS.read_text()
    i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
    body = ""
    for name, m in entries.items():
        body += (f"    {name!r}: dict(cpu_s={m['cpu_s']:.0f}, wall_s={m['wall_s']:.0f}, cores={os.cpu_count()}, "
                 f"load={m['load']:.1f}, status={m.get('status', '?')!r},\n"
                 f"         how=\"scripts/time_demo.py: /usr/bin/time -v taichi-gear {m['argv']}\"),\n")
    TIMINGS.write_text(text[:i] + body + text[j:])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=("demo", "quick"), default=None)
    ap.add_argument("--no-record", action="store_true", help="print only; leave taichi_gear/timings.py alone")
    ap.add_argument("--out", default=None, help="output directory of the demos (default: a temporary one)")
    a = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="time-demo-"))
    runs = {"demo": ["demo", "--quiet", "--out", str(base / "demo")],
            "demo --quick": ["demo", "--quick", "--quiet", "--out", str(base / "quick")]}
    if a.only:
        runs = {k: v for k, v in runs.items() if (k == "demo") == (a.only == "demo")}
    entries, ok = {}, True
    for name, argv in runs.items():
        m = measure(argv, env)
        m["argv"] = name
        statuses = m["done"].split(";", 1)[-1]
        every_ok = all(s.strip().endswith(" ok") for s in statuses.split(","))
        # the promise: the demo exits 0 with every part ok; the quick start exits 0 (ok or warning)
        all_ok = m["rc"] == 0 and (every_ok or name != "demo")
        m["status"] = m["done"].split(":", 1)[0] if m["done"] else "no final line"
        print(f"{name}: exit {m['rc']}, {m['cpu_s']:.1f} CPU-s, {m['wall_s']:.1f} s wall (load {m['load']:.1f} at the "
              f"start); {m['done'] or 'no final line'}; every part ok: {every_ok}")
        if not all_ok:
            print(m["stdout"][-3000:], m["stderr"][-3000:], sep="\n")
            ok = False
        entries[name] = m
    if not a.no_record and ok:
        old = {}
        if not a.only:
            record(entries)
        else:  # keep the other entry as it was
            import importlib.util
            spec = importlib.util.spec_from_file_location("t", TIMINGS)
            t = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(t)
            for k, v in t.MEASURED.items():
                if k not in entries and v.get("cpu_s") is not None:
                    old[k] = dict(v, argv=k, load=v.get("load", float("nan")))
            record({**old, **entries})
        print(f"recorded in {TIMINGS}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
