"""Fig. 2A: MSD / (4 D0) against lag time, log-log, with the slope-1 guide. The lag axis is in
the model's time units (steps x dt; at dt 0.001 one unit is 1000 steps). Takes a sweep directory
(the ensemble MSD of every point: each run's MSD averaged over time origins, then over the
point's runs, one curve per point), run directories (solid: averaged over time origins; dashed:
from the single reference time t0, as the paper), or with `--table MSD.csv` a per-run MSD table
written by `tools/run_table.py --msd-csv` (repeatable; each run's time-averaged MSD averaged over
the runs of a point, solid, and the same of the MSD from t0, dashed and faint). `--d0` is D0 for
a table (default 0.64, `MODEL.md` 5)."""
import argparse
from pathlib import Path

import polars as pl

from tissue_plots import TILDE, is_sweep, label, plt, save, sweep_points, table

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("runs", nargs="*", type=Path, help="a sweep directory, or run directories")
p.add_argument("--table", type=Path, action="append", help="a per-run MSD CSV (repeatable)")
p.add_argument("--d0", type=float, default=0.64, help="with --table: D0 (default 0.64)")
p.add_argument("--title", help="a title (size, length, runs)")
p.add_argument("--out", type=Path, help="PNG to write (default: FIRST/plots/msd.png)")
a = p.parse_args()
if bool(a.runs) == bool(a.table):
    p.error("give a sweep directory, run directories, or --table (one of them)")
if a.table and a.out is None:
    p.error("--table needs --out")
fig, ax = plt.subplots(figsize=(5.6, 4.4))
ylabel = "MSD / 4 D0"
if a.table:
    m = pl.concat([pl.read_csv(t) for t in a.table], how="diagonal_relaxed")
    cmap = plt.get_cmap("viridis")
    ks = sorted(m["k_adh_tilde"].unique())
    for j, k in enumerate(ks):
        c = (m.filter(pl.col("k_adh_tilde") == k).group_by("lag_time")
             .agg(pl.col("msd").mean(), pl.col("msd_t0").mean(), pl.col("repeat").n_unique())
             .sort("lag_time").filter(pl.col("msd") > 0))
        n = c["repeat"].max()
        colour = cmap(j / max(1, len(ks) - 1))
        ax.loglog(c["lag_time"], c["msd"] / (4 * a.d0), color=colour,
                  label=f"K_adh~={k:.2g} ({n} runs)")
        ax.loglog(c["lag_time"], c["msd_t0"] / (4 * a.d0), "--", color=colour, lw=0.6,
                  alpha=0.6)
    ax.plot([], [], "k-", label="time-averaged (over origins)")
    ax.plot([], [], "k--", lw=0.6, alpha=0.6, label="from t0 (the paper's)")
    t = m["lag_time"].unique().sort()
    ylabel = "MSD / 4 D0, mean over runs"
elif len(a.runs) == 1 and is_sweep(a.runs[0]):
    sweep = a.runs[0]
    pts, varied = sweep_points(sweep)
    curves = pl.read_parquet(sorted((sweep / "points_msd").glob("part-*.parquet")))
    cmap = plt.get_cmap("viridis")
    for k, pt in enumerate(pts.iter_rows(named=True)):
        c = curves.filter((pl.col("point") == pt["point"]) & (pl.col("msd") > 0))
        if c.height == 0:
            continue
        d0 = table(sweep / pt["dir"], "diffusivity")["d0"][0]
        name = ", ".join(f"{TILDE[g][0]}={pt[g]:.2g}" for g in varied)
        ax.loglog(c["lag_time"], c["msd"] / (4 * d0), color=cmap(k / max(1, pts.height - 1)),
                  label=f"{name} ({pt['repeats']} runs)")
    t = curves["lag_time"]
    ylabel = "time-averaged MSD / 4 D0, mean over runs"
else:
    for run in a.runs:
        m = table(run, "msd").filter(table(run, "msd")["msd"] > 0)
        d0 = table(run, "diffusivity")["d0"][0]
        line = ax.loglog(m["lag_time"], m["msd"] / (4 * d0), label=label(run))[0]
        ax.loglog(m["lag_time"], m["msd_t0"] / (4 * d0), "--", color=line.get_color(), lw=0.8)
    ax.plot([], [], "k-", label="time-averaged (over origins)")
    ax.plot([], [], "k--", lw=0.8, label="from t0 (the paper's)")
    t = m["lag_time"]
ax.loglog(t, t * 1.0, ":", color="grey", label="slope 1")
ax.set_xlabel("lag time (model time units: steps x dt; 1 = 1000 steps at dt 0.001)")
ax.set_ylabel(ylabel)
if a.title:
    ax.set_title(a.title, fontsize=8)
ax.legend(fontsize=6)
save(fig, a.out or a.runs[0] / "plots" / "msd.png")
