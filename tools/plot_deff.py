"""Fig. 2D-E: effective diffusivity D_eff (log scale, with the fluid threshold) and MSD exponent
beta against K_adh~ = K_adh / K_s. Takes a sweep directory (the points' ensemble values with
standard errors over repeats, fluid blue dots and solid red triangles) or run directories. For a
sweep, `--beta-window FROM TO` adds beta fitted to the ensemble MSD over those lag times (open
squares), and `--beta-cut B` draws a cut such as Fig. S10D's 0.2."""
import argparse
from pathlib import Path

from tissue_plots import (PHASE_STYLE, is_sweep, manifest, plt, save, sweep_points, table,
                          window_beta)

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("runs", nargs="+", type=Path, help="a sweep directory, or run directories")
p.add_argument("--out", type=Path, help="PNG to write (default: FIRST/plots/deff.png)")
p.add_argument("--beta-window", nargs=2, type=float, metavar=("FROM", "TO"),
               help="a sweep: also beta over these lag times of the ensemble MSD")
p.add_argument("--beta-cut", type=float, help="a horizontal line on the beta panel")
a = p.parse_args()
windowed = []  # (K_adh~, beta over --beta-window)
rows = []  # (K_adh~, D_eff, its error, beta, its error, phase)
if len(a.runs) == 1 and is_sweep(a.runs[0]):
    pts, _ = sweep_points(a.runs[0])
    for r in pts.iter_rows(named=True):
        rows.append((r["k_adh"], r["d_eff"], r["d_eff_se"], r["beta"], r["beta_se"], r["phase"]))
    if a.beta_window:
        windowed = sorted((x, b) for x, b in zip(pts["k_adh"], window_beta(a.runs[0], *a.beta_window))
                          if b is not None)
elif a.beta_window:
    p.error("--beta-window needs a sweep directory")
else:
    for run in a.runs:
        p = manifest(run)["params"]
        d = table(run, "diffusivity")
        rows.append((p["k_adh"] / p["k_s"], d["d_eff"][0], None, d["beta"][0], None,
                     d["phase"][0]))
rows = sorted(r for r in rows if r[1] is not None)
threshold = 0.001
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3.5))
for phase, style in PHASE_STYLE.items():
    sel = [r for r in rows if r[5] == phase]
    if not sel:
        continue
    x = [r[0] for r in sel]
    ax1.errorbar(x, [r[1] for r in sel], yerr=[r[2] or 0 for r in sel], ls="none",
                 label=phase, **style)
    ax2.errorbar(x, [r[3] for r in sel], yerr=[r[4] or 0 for r in sel], ls="none", **style)
ax1.plot([r[0] for r in rows], [r[1] for r in rows], "-", color="grey", lw=0.6)
ax2.plot([r[0] for r in rows], [r[3] for r in rows], "-", color="grey", lw=0.6)
ax1.set_yscale("log")
ax1.axhline(threshold, ls="--", color="grey", label="0.001")
ax1.set_xlabel("K_adh~")
ax1.set_ylabel("D_eff")
ax1.legend(fontsize=7)
ax2.axhline(1.0, ls=":", color="grey")
if windowed:
    lo, hi = a.beta_window
    ax2.plot([w[0] for w in windowed], [w[1] for w in windowed], "s--", mfc="none", color="k",
             lw=0.6, label=f"lags {lo:g} to {hi:g}")
    ax2.legend(fontsize=7)
if a.beta_cut is not None:
    ax2.axhline(a.beta_cut, ls="--", color="tab:red", lw=0.8)
ax2.set_xlabel("K_adh~")
ax2.set_ylabel("MSD exponent beta")
for ax in (ax1, ax2):
    if rows and min(r[0] for r in rows) > 0:
        ax.set_xscale("log")
save(fig, a.out or a.runs[0] / "plots" / "deff.png")
