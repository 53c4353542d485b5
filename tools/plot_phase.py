"""Fig. 3 (and Fig. S4): a phase diagram from a two-parameter sweep, in the paper's axes: the
inverse dimensionless parameters (1/K_adh~, 1/P~, 1/D_r~; v0~ itself), blue dots fluid and red
triangles solid by the points' ensemble D_eff (the 0.001 rule of the analysis)."""
import argparse
from pathlib import Path

from tissue_plots import PHASE_STYLE, TILDE, plt, save, sweep_points

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("sweep", type=Path, help="the sweep's output directory")
p.add_argument("--out", type=Path, help="PNG to write (default: SWEEP/plots/phase.png)")
a = p.parse_args()
pts, varied = sweep_points(a.sweep)
if len(varied) != 2:
    raise SystemExit(f"{a.sweep}: a phase diagram needs a sweep over two of K_adh, P, D_r, v0; "
                     f"this one varies {varied or 'none'}")
# The paper's axis order: K_adh, then P, then D_r on x; v0 on y.
order = ["k_adh", "p", "d_r", "v0"]
x, y = sorted(varied, key=order.index)


def axis(g):
    name = TILDE[g][0]
    if g == "v0":
        return pts[g], name
    return 1.0 / pts[g], f"1 / {name}"


(xv, xl), (yv, yl) = axis(x), axis(y)
fluid = (pts["phase"] == "fluid").to_list()
solid = (pts["phase"] == "solid").to_list()
fig, ax = plt.subplots(figsize=(4.5, 4))
ax.scatter([v for v, f in zip(xv, fluid) if f], [v for v, f in zip(yv, fluid) if f],
           **PHASE_STYLE["fluid"], label="fluid (D_eff > 0.001)")
ax.scatter([v for v, s in zip(xv, solid) if s], [v for v, s in zip(yv, solid) if s],
           **PHASE_STYLE["solid"], label="solid")
missing = [not (f or s) for f, s in zip(fluid, solid)]
if any(missing):
    ax.scatter([v for v, m in zip(xv, missing) if m], [v for v, m in zip(yv, missing) if m],
               marker="x", color="grey", label="not analysed")
ax.set_xscale("log")
if y != "v0":
    ax.set_yscale("log")
ax.set_xlabel(xl)
ax.set_ylabel(yl)
# Above the axes, so that it hides no point of the grid.
ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
save(fig, a.out or a.sweep / "plots" / "phase.png")
