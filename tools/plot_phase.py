"""Fig. 3 (and Fig. S4): a phase diagram from a two-parameter sweep, in the paper's axes: the
inverse dimensionless parameters (1/K_adh~, 1/P~, 1/D_r~; v0~ itself), dots fluid and triangles
solid by the points' ensemble D_eff (the 0.001 rule of the analysis), each coloured by its
D_eff, with the boundary drawn between neighbouring points of opposite phase. The title says
how many runs each point has. A point whose error reaches the threshold is ringed: for points of
two or more runs, their Student-t 95% interval (the table's `_t95_low`/`_t95_high` columns, else
from `d_eff_se` over `n` or `repeats` runs); for a single run, with `--single-run-cv CV`, the
95% spread of one run about its value, D_eff exp(+-t s) with s = sqrt(ln(1 + CV^2)) (log-normal)
and t the 97.5% quantile of Student's t with `--cv-df` degrees of freedom: CV is the
between-run coefficient of variation of one run's D_eff measured elsewhere (docs/validation.md
gives 0.40 over 26 degrees of freedom, from the 64-cell Fig. 2 repeats next to the line).

The points come from the sweep directory's `points` table, or with `--table` from a CSV of the
same columns (`tools/sweep_table.py --csv` writes one; docs/validation/ holds the shipped sweeps'),
whose first two columns are the swept parameters (`k_adh_tilde`, `p_tilde`, `d_r_tilde`,
`v0_tilde`).

Usage: plot_phase.py SWEEP_DIR [--out FILE.png]
       plot_phase.py --table POINTS.csv --out FILE.png [--single-run-cv CV --cv-df DF]
"""
import argparse
import math
import sys
from pathlib import Path

import matplotlib.colors
import polars as pl

from intervals import from_se, t975
from tissue_plots import PHASE_STYLE, SWEPT, TILDE, plt, save, sweep_points

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("sweep", type=Path, nargs="?", help="the sweep's output directory")
p.add_argument("--table", type=Path, help="a CSV of the points instead of a sweep directory")
p.add_argument("--out", type=Path, help="PNG to write (default: SWEEP/plots/phase.png)")
p.add_argument("--single-run-cv", type=float, metavar="CV",
               help="ring single runs within this run-to-run spread of the threshold")
p.add_argument("--cv-df", type=int, default=26, help="degrees of freedom of --single-run-cv")
p.add_argument("--threshold", type=float, default=1e-3)
a = p.parse_args()
if (a.sweep is None) == (a.table is None):
    sys.exit("give a sweep directory or --table CSV (one of them)")
if a.table is not None:
    if a.out is None:
        sys.exit("--table needs --out")
    pts = pl.read_csv(a.table)
    varied = [SWEPT[c] for c in pts.columns[:2] if c in SWEPT]
    pts = pts.rename({c: SWEPT[c] for c in pts.columns[:2] if c in SWEPT})
    source = a.table
else:
    pts, varied = sweep_points(a.sweep)
    source = a.sweep
if len(varied) != 2:
    sys.exit(f"{source}: a phase diagram needs a sweep over two of K_adh, P, D_r, v0; "
             f"this one varies {varied or 'none'}")
# The paper's axis order: K_adh, then P, then D_r on x; v0 on y.
order = ["k_adh", "p", "d_r", "v0"]
x, y = sorted(varied, key=order.index)


def axis(g, values):
    name = TILDE[g][0]
    if g == "v0":
        return list(values), name
    return [1.0 / v for v in values], f"1 / {name}"


(xv, xl), (yv, yl) = axis(x, pts[x]), axis(y, pts[y])
phase = pts["phase"].to_list()
ratio = "d_eff" if "d_eff" in pts.columns else "d_eff_ratio"
d_eff = pts[ratio].to_list()
count = "n" if "n" in pts.columns else "repeats"
runs = [r or 1 for r in pts[count].to_list()]
# Each point's error about the threshold: its t-interval over its runs, or a single run's spread.
near = []
for i, (v, n) in enumerate(zip(d_eff, runs)):
    if v is None:
        continue
    if n > 1:
        if ratio + "_t95_low" in pts.columns:
            lo, hi = pts[ratio + "_t95_low"][i], pts[ratio + "_t95_high"][i]
        else:
            lo, hi = from_se(v, pts[ratio + "_se"][i] if ratio + "_se" in pts.columns else None, n)
    elif a.single_run_cv:
        f = math.exp(t975(a.cv_df) * math.sqrt(math.log(1 + a.single_run_cv ** 2)))
        lo, hi = v / f, v * f
    else:
        lo = hi = None
    if lo is not None and lo <= a.threshold <= hi:
        near.append(i)
fig, ax = plt.subplots(figsize=(5.2, 4.2))
known = [v for v in d_eff if v is not None and v > 0]
norm = matplotlib.colors.LogNorm(vmin=min(known), vmax=max(known)) if known else None
scatter = None
STYLE = dict(PHASE_STYLE, **{"on the line": dict(marker="D", color="tab:purple")})
for ph, text in [("fluid", "fluid (D_eff > 0.001)"), ("solid", "solid"),
                 ("on the line", "on the line (by its table)")]:
    idx = [i for i, q in enumerate(phase) if q == ph]
    if not idx:
        continue
    if norm is None:
        ax.scatter([xv[i] for i in idx], [yv[i] for i in idx], **STYLE[ph], label=text)
        continue
    # D_eff <= 0 (a slope that fell) has no place on the log colour scale: drawn at its bottom.
    colours = [max(d_eff[i] or 0.0, norm.vmin) for i in idx]
    scatter = ax.scatter([xv[i] for i in idx], [yv[i] for i in idx], c=colours, norm=norm,
                         cmap="viridis", marker=STYLE[ph]["marker"], s=60,
                         edgecolors="black", linewidths=0.6, label=text)
if near:
    single = all(runs[i] == 1 for i in near)
    how = (f"a single run's 95% spread (CV {a.single_run_cv:g})" if single
           else "its 95% t-interval")
    ax.scatter([xv[i] for i in near], [yv[i] for i in near], marker="o", s=190,
               facecolors="none", edgecolors="black", linewidths=1.2, ls="--",
               label=f"0.001 within {how}: on the line")
missing = [i for i, q in enumerate(phase) if q not in ("fluid", "solid", "on the line")]
if missing:
    ax.scatter([xv[i] for i in missing], [yv[i] for i in missing], marker="x", color="grey",
               label="not analysed")
# The boundary: along x in each row of constant y, the geometric midpoint between neighbouring
# points of opposite phase; rows with exactly one crossing are joined in order of y.
rows = {}
for i in range(len(phase)):
    rows.setdefault(yv[i], []).append(i)
crossings = []
for yk in sorted(rows):
    row = sorted((i for i in rows[yk] if phase[i] in ("fluid", "solid")), key=lambda i: xv[i])
    pairs = [(i, j) for i, j in zip(row, row[1:]) if phase[i] != phase[j]]
    here = [math.sqrt(xv[i] * xv[j]) for i, j in pairs]
    crossings.append((yk, here))
    for i, j in pairs:
        print(f"boundary at {yl} = {yk:.4g}: {xl} between {xv[i]:.4g} ({phase[i]}) and "
              f"{xv[j]:.4g} ({phase[j]})")
    ax.scatter(here, [yk] * len(here), marker="|", s=220, color="black", linewidths=1.5)
single = [(c[0], yk) for yk, c in crossings if len(c) == 1]
if len(single) > 1:
    ax.plot([c[0] for c in single], [c[1] for c in single], color="black", lw=1, ls="--",
            label="boundary (between neighbouring points)")
elif any(c for _, c in crossings):
    ax.scatter([], [], marker="|", color="black", label="boundary (between neighbouring points)")
ax.set_xscale("log")
if y != "v0":
    ax.set_yscale("log")
ax.set_xlabel(xl)
ax.set_ylabel(yl)
nr = sorted(set(runs))
ax.set_title(("one run per point" if nr == [1] else
              f"{nr[0]}-{nr[-1]} runs per point" if len(nr) > 1 else f"{nr[0]} runs per point")
             + f"; {len(near)} of {len(d_eff)} points on the line", fontsize=8, y=1.16)
if scatter is not None:
    bar = fig.colorbar(scatter, ax=ax, label="D_eff, ratio (mean over a point's runs)")
    if norm.vmin < 1e-3 < norm.vmax:
        bar.ax.axhline(1e-3, color="red", lw=1.5)  # the fluid-solid threshold
# Above the axes, so that it hides no point of the grid.
ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
save(fig, a.out or a.sweep / "plots" / "phase.png")
