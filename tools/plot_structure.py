"""Fig. 4F-G and 5C across a sweep: the mean shape index <S>, its spread sigma_S and the alpha2
peak against K_adh~, with Student-t 95% intervals over each point's n runs (from the table's
`_se` columns and `n`, or `repeats`; `tools/intervals.py`), fluid blue dots, solid red triangles,
`on the line` (the point's D_eff interval contains 0.001) purple diamonds.
sigma_S is the paper's (the spread over time of the cell-averaged S, `sigma_s_time`) where the
table has it, else the spread over cells; the panel says which, and over which window the shape
columns were averaged (`shape_window`). The alpha2 panel shows the mean of the runs' own peaks
and the peak of the pooled repeats (open squares), of the alpha2 averaged over time origins
(`alpha2_origins`) where the table has it, with the runs' peaks from t0 as crosses, else of
alpha2 from t0. Reads SWEEP/plots/table.csv, written by
`tools/sweep_table.py SWEEP`, or the tables given with `--table` (several are joined, as the
committed `fig2_paper.csv` and `fig2_region3.csv`); without a sweep directory the tables' own
`k_adh_tilde` column is the x axis. Prints each panel's points."""
import argparse
import sys
from pathlib import Path

import polars as pl

from intervals import t975
from tissue_plots import PHASE_STYLE, plt, save, sweep_points

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("sweep", type=Path, nargs="?", help="a sweep directory")
p.add_argument("--table", type=Path, action="append",
               help="a sweep_table.py CSV (default: SWEEP/plots/table.csv); repeat to join several")
p.add_argument("--out", type=Path, help="PNG to write (default: SWEEP/plots/structure.png)")
a = p.parse_args()
if a.sweep is None and not a.table:
    p.error("give a sweep directory, or --table with a sweep_table.py CSV")
if a.sweep is None and a.out is None:
    p.error("--out is needed without a sweep directory")
csvs = a.table or [a.sweep / "plots" / "table.csv"]
for csv in csvs:
    if not csv.is_file():
        sys.exit(f"{csv}: no such table; run `python3 tools/sweep_table.py SWEEP --csv {csv}` first")
t = pl.concat([pl.read_csv(c) for c in csvs], how="diagonal_relaxed")
if a.sweep is not None and len(csvs) == 1:
    pts, _ = sweep_points(a.sweep)
    if pts.height != t.height:
        sys.exit(f"{csvs[0]}: {t.height} rows for {pts.height} points; rerun tools/sweep_table.py")
    t = t.with_columns(pts["k_adh"].alias("x")).sort("x")
elif "k_adh_tilde" in t.columns:
    t = t.with_columns(pl.col("k_adh_tilde").alias("x")).sort("x")
else:
    sys.exit(f"{', '.join(map(str, csvs))}: no k_adh_tilde column; give the sweep directory")
fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
window = ""
if "shape_window" in t.columns and t["shape_window"].null_count() < t.height:
    w = t["shape_window"].drop_nulls().unique().to_list()
    window = " (active times " + ", ".join(w) + ")" if w != ["t0-end"] else " (from t0)"
if "sigma_s_time" in t.columns and t["sigma_s_time"].null_count() == 0:
    sigma = ("sigma_s_time", "sigma_S over time (the paper's)")
else:
    sigma = ("sigma_s", "sigma_S over cells, mean over frames")
# The origin-averaged alpha2 where the table has it: from t0 alone, 256 cells give a peak that
# is the largest of the noise at long lags.
origins = "alpha2_origins" in t.columns and t["alpha2_origins"].null_count() == 0
a2 = ("alpha2_origins", "alpha2 peak (over origins, first half)") if origins else \
    ("alpha2_peak", "alpha2 peak (from t0)")
pooled = "alpha2_origins_pooled" if origins else "alpha2_pooled"
panels = [("s", "<S>" + window), sigma, a2]
STYLE = dict(PHASE_STYLE, **{"on the line": dict(marker="D", color="tab:purple")})
count = "n" if "n" in t.columns else "repeats"
ns = sorted(set(t[count].to_list()))
for ax, (col, name) in zip(axes, panels):
    for phase, style in STYLE.items():
        sel = t.filter(pl.col("phase") == phase)
        if sel.height:
            err = None
            if col + "_se" in sel.columns:
                # The 95% t-interval's half-width: t(0.975, n-1) standard errors, over the runs
                # the column was computed from (`n_from_directories` for the origin-averaged
                # alpha2 of a table rebuilt by `sweep_table.py --from-runs`).
                runs = (sel["n_from_directories"] if col.startswith("alpha2_origins")
                        and "n_from_directories" in sel.columns else sel[count])
                err = [e * t975(n - 1) if e is not None and n and n > 1 else 0
                       for e, n in zip(sel[col + "_se"], runs)]
            ax.errorbar(sel["x"], sel[col], yerr=err, ls="none", capsize=2, label=phase, **style)
    ax.plot(t["x"], t[col], "-", color="grey", lw=0.6)
    print(f"{name}: " + ", ".join(f"({x:.3g}, {y:.4g})" for x, y in zip(t["x"], t[col])))
    ax.set_xlabel("K_adh~")
    ax.set_ylabel(name)
    if t["x"].min() > 0:
        ax.set_xscale("log")
if pooled in t.columns:
    axes[2].plot(t["x"], t[pooled], "s", mfc="none", color="k", label="pooled repeats")
if origins:
    axes[2].plot(t["x"], t["alpha2_peak"], "x", color="grey", label="runs' peak from t0 (the paper's)")
axes[2].legend(fontsize=7)
fig.suptitle("bars: 95% t-interval over the n = " + (f"{ns[0]}-{ns[-1]}" if len(ns) > 1 else
                                                     str(ns[0])) + " runs of each point",
             fontsize=8)
save(fig, a.out or a.sweep / "plots" / "structure.png")
