"""One column of a points table against another, one line per value of a grouping column, with
the points' phases as the paper marks them (fluid dots, solid triangles): the panels that are a
view of a sweep's table, such as Fig. S9B-C (D_eff and <S>_Vor against K_adh~ for each D_r~) and
the inset of Fig. 4F (D_eff against <S>). Reads a CSV (`tools/sweep_table.py --csv`, or the
committed ones in docs/validation/) and prints each series' points.

Usage: plot_table.py CSV --x COL --y COL [--group COL] [--order COL] [--logx] [--logy] [--hline Y]
                     [--xlabel TEXT] [--ylabel TEXT] [--title TEXT] --out FILE.png
(a K_adh~ of 0 on a log x axis is drawn at the left edge and said so)
"""
import argparse
import sys
from pathlib import Path

import polars as pl

from tissue_plots import PHASE_STYLE, plt, save

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("csv", type=Path)
p.add_argument("--x", required=True)
p.add_argument("--y", required=True)
p.add_argument("--group", help="one series per value of this column")
p.add_argument("--order", help="join each series' points in the order of this column (default x)")
p.add_argument("--logx", action="store_true")
p.add_argument("--logy", action="store_true")
p.add_argument("--hline", type=float, action="append", default=[], help="a reference line")
p.add_argument("--xlabel")
p.add_argument("--ylabel")
p.add_argument("--title")
p.add_argument("--out", type=Path, required=True)
a = p.parse_args()
t = pl.read_csv(a.csv)
for c in [a.x, a.y] + [c for c in (a.group, a.order) if c]:
    if c not in t.columns:
        sys.exit(f"{a.csv}: no column {c!r} (it has {', '.join(t.columns)})")
t = t.filter(pl.col(a.x).is_not_null() & pl.col(a.y).is_not_null())
groups = sorted(t[a.group].unique().to_list()) if a.group else [None]
positive = [v for v in t[a.x].to_list() if v > 0]
left = min(positive) / 3 if positive else 1.0
fig, ax = plt.subplots(figsize=(7, 4) if a.group else (5.5, 4))
# A point whose interval contains the threshold has no phase (`on the line`, sweep_table.py).
STYLE = dict(PHASE_STYLE, **{"on the line": dict(marker="D")})
for k, g in enumerate(groups):
    s = (t if g is None else t.filter(pl.col(a.group) == g)).sort(a.order or a.x)
    xs = [x if x > 0 or not a.logx else left for x in s[a.x].to_list()]
    ys = s[a.y].to_list()
    phases = s["phase"].to_list() if "phase" in s.columns else [None] * s.height
    name = "" if g is None else f"{a.group} = {g:g}"
    line = ax.plot(xs, ys, "-", lw=0.8, label=name or None)[0]
    for ph, style in STYLE.items():
        sel = [(x, y) for x, y, q in zip(xs, ys, phases) if q == ph]
        if sel:
            ax.plot([x for x, _ in sel], [y for _, y in sel], ls="none", marker=style["marker"],
                    color=line.get_color(), mec="black", mew=0.5,
                    label=ph if k == 0 else None)
    print(f"{name or a.csv.name}: " + ", ".join(f"({x:.4g}, {y:.4g})" for x, y in
                                               zip(s[a.x].to_list(), ys)))
for h in a.hline:
    ax.axhline(h, ls="--", color="grey", lw=0.8, label=f"{a.y} = {h:g}")
if a.logx:
    ax.set_xscale("log")
if a.logy:
    ax.set_yscale("log")
zero = a.logx and any(v <= 0 for v in t[a.x].to_list())
ax.set_xlabel((a.xlabel or a.x) + (" (0 drawn at the left edge)" if zero else ""))
ax.set_ylabel(a.ylabel or a.y)
on_line = "phase" in t.columns and "on the line" in t["phase"].to_list()
ax.set_title("dots fluid, triangles solid" + (", diamonds on the line" if on_line else "")
             + (f"; {a.title}" if a.title else ""), fontsize=8)
if a.group:
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
else:
    ax.legend(fontsize=7)
save(fig, a.out)
