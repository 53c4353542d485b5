"""Fig. 2A: MSD / (4 D0) against lag time, log-log, with the slope-1 guide. Takes a sweep
directory (the ensemble MSD of every point, averaged over its repeats, one curve per point) or
run directories (solid: averaged over time origins; dashed: from the single reference time t0,
as the paper)."""
import argparse
from pathlib import Path

import polars as pl

from tissue_plots import TILDE, is_sweep, label, plt, save, sweep_points, table

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("runs", nargs="+", type=Path, help="a sweep directory, or run directories")
p.add_argument("--out", type=Path, help="PNG to write (default: FIRST/plots/msd.png)")
a = p.parse_args()
fig, ax = plt.subplots(figsize=(5, 4))
if len(a.runs) == 1 and is_sweep(a.runs[0]):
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
                  label=name)
    t = curves["lag_time"]
else:
    for run in a.runs:
        m = table(run, "msd").filter(table(run, "msd")["msd"] > 0)
        d0 = table(run, "diffusivity")["d0"][0]
        line = ax.loglog(m["lag_time"], m["msd"] / (4 * d0), label=label(run))[0]
        ax.loglog(m["lag_time"], m["msd_t0"] / (4 * d0), "--", color=line.get_color(), lw=0.8)
    t = m["lag_time"]
ax.loglog(t, t * 1.0, ":", color="grey", label="slope 1")
ax.set_xlabel("lag time")
ax.set_ylabel("MSD / 4 D0")
ax.legend(fontsize=6)
save(fig, a.out or a.runs[0] / "plots" / "msd.png")
