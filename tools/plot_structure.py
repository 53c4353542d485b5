"""Fig. 4F-G and 5C across a sweep: the mean shape index <S>, its spread sigma_S and the alpha2
peak against K_adh~, with standard errors over repeats (fluid blue dots, solid red triangles).
The alpha2 panel shows the mean of the runs' own peaks and the peak of the pooled repeats
(open squares). Reads SWEEP/plots/table.csv, written by `tools/sweep_table.py SWEEP`."""
import argparse
import sys
from pathlib import Path

import polars as pl

from tissue_plots import PHASE_STYLE, plt, save, sweep_points

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("sweep", type=Path, help="a sweep directory")
p.add_argument("--table", type=Path, help="the sweep_table.py CSV (default: SWEEP/plots/table.csv)")
p.add_argument("--out", type=Path, help="PNG to write (default: SWEEP/plots/structure.png)")
a = p.parse_args()
csv = a.table or a.sweep / "plots" / "table.csv"
if not csv.is_file():
    sys.exit(f"{csv}: no such table; run `python3 tools/sweep_table.py {a.sweep}` first")
t = pl.read_csv(csv)
pts, _ = sweep_points(a.sweep)
if pts.height != t.height:
    sys.exit(f"{csv}: {t.height} rows for {pts.height} points; rerun tools/sweep_table.py")
t = t.with_columns(pts["k_adh"].alias("x")).sort("x")
fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
panels = [("s", "<S>"), ("sigma_s", "sigma_S"), ("alpha2_peak", "alpha2 peak")]
for ax, (col, name) in zip(axes, panels):
    for phase, style in PHASE_STYLE.items():
        sel = t.filter(pl.col("phase") == phase)
        if sel.height:
            se = sel[col + "_se"].fill_null(0) if col + "_se" in sel.columns else None
            ax.errorbar(sel["x"], sel[col], yerr=se, ls="none", capsize=2, label=phase, **style)
    ax.plot(t["x"], t[col], "-", color="grey", lw=0.6)
    ax.set_xlabel("K_adh~")
    ax.set_ylabel(name)
    if t["x"].min() > 0:
        ax.set_xscale("log")
if "alpha2_pooled" in t.columns:
    axes[2].plot(t["x"], t["alpha2_pooled"], "s", mfc="none", color="k", label="pooled repeats")
axes[2].legend(fontsize=7)
save(fig, a.out or a.sweep / "plots" / "structure.png")
