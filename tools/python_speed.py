"""The Python package against the binary, on one scene: alternately (A B A B ...) the whole
process of `tissue-ecs scene` and of a Python script running the same scene with
`tissue_ecs.Simulation(...).run()`, then the Python run with a probe every 5000 steps (the
centre of every cell, into `analysis/centres`). Prints each pair's wall times and ratio, and the
median ratios: Python / binary, and probe / no probe.

Default scene: the paper tissue (256 cells of 50 beads, box 46) with the quickstart protocol cut
to 2e3 passive + 2e4 active steps, frames every 5000, no in-run analysis.

Usage: python_speed.py BINARY [--pairs N] [--threads T] [--steps S]
"""
import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("binary")
p.add_argument("--pairs", type=int, default=5)
p.add_argument("--threads", type=int, default=1)
p.add_argument("--steps", type=int, default=20000)
a = p.parse_args()

SCENE = f"""Scene(
    seed: 4,
    box: Periodic(side: 46.0),
    cells: Random(count: 256, beads: 50, radius: 1.0),
    params: (p_tilde: 0.20833333333333334, v0_tilde: 0.016666666666666666,
             d_r_tilde: 0.0005208333333333333, k_adh_tilde: 0.00083333333333333339),
    stages: [Passive(steps: 2000), Active(steps: {a.steps})],
    output: (frames: (trigger: Periodic(period: 5000)), observables: Periodic(period: 5000)),
)"""

PY = """
import sys, numpy as np, tissue_ecs as te
sim = te.Simulation(te.Scene.from_file(sys.argv[1]), out=sys.argv[2], threads=int(sys.argv[3]),
                    overwrite=True)
if sys.argv[4] == "probe":
    sim.add_probe(lambda s: {"cell": np.arange(s.x.shape[0]), "cx": s.x.mean(1), "cy": s.y.mean(1)},
                  every=5000, name="centres")
r = sim.run(progress=False)
assert r["status"] == "completed", r
"""


def timed(cmd):
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


with tempfile.TemporaryDirectory() as d:
    scene = Path(d) / "speed.ron"
    scene.write_text(SCENE)
    out = str(Path(d) / "run")
    binary = [a.binary, "scene", str(scene), "--out", out, "--overwrite", "--threads", str(a.threads)]
    python = [sys.executable, "-c", PY, str(scene), out, str(a.threads)]
    runs = {"binary": binary, "python": python + ["plain"], "probe": python + ["probe"]}
    for cmd in runs.values():  # warm-up: page cache, first import
        timed(cmd)
    times = {k: [] for k in runs}
    for i in range(a.pairs):
        for k, cmd in runs.items():
            times[k].append(timed(cmd))
        print(f"pair {i}: " + ", ".join(f"{k} {v[-1]:.3f} s" for k, v in times.items()), flush=True)
    py_vs_bin = [p / b for p, b in zip(times["python"], times["binary"])]
    probe_vs = [q / p for q, p in zip(times["probe"], times["python"])]
    beads = 256 * 50 * (2000 + a.steps)
    print(f"median wall: binary {statistics.median(times['binary']):.3f} s "
          f"({beads / statistics.median(times['binary']):.3e} bead-steps/s), python "
          f"{statistics.median(times['python']):.3f} s, python with probe "
          f"{statistics.median(times['probe']):.3f} s ({a.threads} thread(s))")
    print(f"python / binary: median {statistics.median(py_vs_bin):.4f} "
          f"(min {min(py_vs_bin):.4f}, max {max(py_vs_bin):.4f})")
    print(f"probe / no probe: median {statistics.median(probe_vs):.4f} "
          f"(min {min(probe_vs):.4f}, max {max(probe_vs):.4f})")
