"""One row per run of a sweep (or per run directory given), for results that must outlive the
run directories: the swept parameters, repeat, seed, status, steps, D_eff by the paper's
estimator and by the ratio with their windows, each with the run's own error over cells
(`_se_cells`, `docs/output.md`) where the run's analysis has it, the slope estimate, beta, the
phase and the estimator that decided it, and the run's window means of phi, phi', <S>, sigma_S (over cells),
the paper's sigma_S (over time), <S>_Vor, Z, k of the k-gamma area fit, the alpha2 peak and its
lag, wall time and speed.
The shape columns (<S>, both sigma_S, <S>_Vor) are over the paper's averaging window (active
times 5000-10000) where the run reaches it, as `shape_window` says (`tissue_plots.shape_frames`).
Writes it as CSV (`--csv`, default SWEEP/plots/runs.csv) and, with `--msd-csv`, each run's MSD
(time-averaged and from t0) and alpha2 from t0 at about 60 log-spaced lags.

Because D_eff by the ratio or the paper's slope is linear in the MSD, the mean over repeats of
these per-run values equals the estimate on the repeats' mean MSD (as `points/` computes it),
so the table of a point can be rebuilt from these rows alone: `tools/sweep_table.py --points
POINTS.csv --from-runs RUNS.csv` rebuilds its interval columns (n, mean, sd and Student-t 95%
interval per estimator, the phases by them, and whether the seeds are shared across points).
The seed is each run's manifest's; where runs at different points share one (a sweep with
`seeds: Common`), the script says so: their errors are correlated.

Usage: run_table.py SWEEP_OR_RUN... [--csv OUT] [--msd-csv OUT] [--completed]
"""
import argparse
import json
import math
from pathlib import Path

import polars as pl

from tissue_plots import shape_frames

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("dirs", nargs="+", type=Path)
p.add_argument("--csv", type=Path)
p.add_argument("--msd-csv", type=Path)
p.add_argument("--completed", action="store_true", help="only runs whose status is completed")
a = p.parse_args()


def runs_of(d):
    if (d / "manifest.json").is_file():
        return [d]
    return sorted(m.parent for m in d.glob("**/manifest.json"))


def read(run, table):
    parts = sorted((run / "analysis" / table).glob("part-*.parquet"))
    return pl.read_parquet(parts) if parts else None


def first(df, col):
    return df[col][0] if df is not None and col in df.columns and df.height else None


def hive(run):
    out = {}
    for part in run.parts:
        if "=" in part:
            k, v = part.split("=", 1)
            out[k] = int(v) if k == "repeat" else float(v)
    return out


rows, msd_rows = [], []
for d in a.dirs:
    for run in runs_of(d):
        m = json.loads((run / "manifest.json").read_text())
        if a.completed and m["status"] != "completed":
            continue
        row = hive(run)
        row.update(dir=str(run), seed=m.get("seed"), status=m["status"], cells=m["cells"],
                   steps_done=m.get("steps_done"),
                   active_steps=sum(s["steps"] for s in m["stages"] if s["kind"] == "active"),
                   wall_seconds=m.get("wall_seconds"),
                   bead_steps_per_second=m.get("bead_steps_per_second"))
        diff = read(run, "diffusivity")
        row.update(d_eff_paper=first(diff, "d_eff_paper"),
                   paper_from_time=first(diff, "paper_from_time"),
                   paper_to_time=first(diff, "paper_to_time"),
                   d_eff_ratio=first(diff, "d_eff"), d_eff_slope=first(diff, "d_eff_slope"),
                   # The run's own errors over cells (a lower bound: cells move together),
                   # empty for runs analysed before the diffusivity table had them.
                   d_eff_ratio_se_cells=first(diff, "d_eff_se_cells"),
                   d_eff_paper_se_cells=first(diff, "d_eff_paper_se_cells"),
                   ratio_from_time=first(diff, "window_from_time"),
                   ratio_to_time=first(diff, "window_to_time"),
                   beta=first(diff, "beta"), phase=first(diff, "phase"),
                   phase_estimator=first(diff, "phase_estimator"), d0=first(diff, "d0"))
        t = read(run, "tissue")
        if t is not None and t.height:
            row.update(phi=t["area_fraction"].mean(), phi_prime=t["area_fraction_prime"].mean(),
                       z=t["mean_z"].mean())
            t, window = shape_frames(run, t)
            row.update(shape_window=window, s=t["mean_shape_index"].mean(),
                       sigma_s=t["sigma_shape_index"].mean(),
                       sigma_s_time=t["mean_shape_index"].std(),
                       s_vor=t["mean_voronoi_shape_index"].mean())
        shape = read(run, "shape")
        row.update(k_gamma=first(shape, "k_gamma"))
        msd = read(run, "msd")
        if msd is not None and msd.height:
            k = msd["alpha2_t0"].arg_max()
            row.update(alpha2_peak=msd["alpha2_t0"][k], dt_star=msd["lag_steps"][k])
            n = msd.height
            keep = sorted({min(n - 1, round(math.exp(i * math.log(n) / 60))) for i in range(61)})
            for i in keep:
                r = msd.row(i, named=True)
                msd_rows.append({**hive(run), "lag_steps": r["lag_steps"],
                                 "lag_time": r["lag_time"], "msd": r["msd"],
                                 "msd_t0": r["msd_t0"], "alpha2_t0": r["alpha2_t0"]})
        rows.append(row)
df = pl.DataFrame(rows, infer_schema_length=None)
out = a.csv or a.dirs[0] / "plots" / "runs.csv"
out.parent.mkdir(parents=True, exist_ok=True)
df.write_csv(out)
print(out, df.height, "runs")
# Runs at different points with one seed (common random numbers across the grid).
points = {}
for r in rows:
    key = tuple((k, v) for k, v in r.items() if k not in ("repeat", "dir", "seed", "status")
                and k in hive(Path(r["dir"])))
    points.setdefault(r["seed"], set()).add(key)
if any(len(v) > 1 for v in points.values()):
    print("seeds shared across points: errors of different points are correlated")
if a.msd_csv:
    pl.DataFrame(msd_rows).write_csv(a.msd_csv)
    print(a.msd_csv, len(msd_rows), "rows")
