"""Fig. 2D-E: effective diffusivity D_eff (log scale, with the fluid threshold) and MSD exponent
beta against K_adh~ = K_adh / K_s. Takes a sweep directory (the points' ensemble values with
standard errors over repeats) or run directories. D_eff is drawn by each estimator the runs have,
named with its lag window: the paper's (slope of the MSD from t0 over lags 5e6-1e7 iterations,
filled markers; only for runs as long as the paper's) and the ratio MSD / (4 D0 dt) of the
time-averaged MSD (open markers). Markers: fluid blue dots, solid red triangles, by the phase
the points were given (and the estimator that decided it, in the legend). The title gives the
size, length and repeats. For a sweep, `--beta-window FROM TO` adds beta fitted to the ensemble
MSD over those lag times (open squares), and `--beta-cut B` draws a cut such as Fig. S10D's 0.2.
The x axis is logarithmic (a point at K_adh~ = 0 is drawn at the left edge and said so).

`--table CSV LABEL` (repeatable) draws point tables written before (docs/validation/ holds the
shipped sweeps') instead of directories, each as a series named LABEL, which should give the
size, length, repeats and lag window; K_adh~ is the `k_adh_tilde` column, or `k_adh` over
`--k-s`; with `--beta-window FROM TO` the table's `beta_window` column is beta over those lags."""
import argparse
from pathlib import Path

from matplotlib.ticker import NullFormatter

from tissue_plots import (PHASE_STYLE, is_sweep, manifest, plt, save, sweep_points, table,
                          window_beta)

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("runs", nargs="*", type=Path, help="a sweep directory, or run directories")
p.add_argument("--table", nargs=2, action="append", metavar=("CSV", "LABEL"),
               help="a table of points instead of directories (repeatable)")
p.add_argument("--k-s", type=float, help="with --table: K_s, for a table of k_adh")
p.add_argument("--out", type=Path, help="PNG to write (default: FIRST/plots/deff.png)")
p.add_argument("--beta-window", nargs=2, type=float, metavar=("FROM", "TO"),
               help="a sweep: also beta over these lag times of the ensemble MSD")
p.add_argument("--beta-cut", type=float, help="a horizontal line on the beta panel")
a = p.parse_args()
if bool(a.runs) == bool(a.table):
    p.error("give a sweep directory, run directories, or --table (one of them)")
if a.table and a.out is None:
    p.error("--table needs --out")


def window_of(run, lo, hi):
    d = table(run, "diffusivity")
    if d is None or lo not in d.columns or d[lo][0] is None:
        return None
    return f"{d[lo][0]:g}-{d[hi][0]:g}"


windowed = []  # (K_adh~, beta over --beta-window)
# Per point: K_adh~, D_eff paper, its error, ratio, its error, beta, its error, phase, estimator
rows = []
if a.table:
    import polars as pl

    series = []
    for path, name in a.table:
        t = pl.read_csv(path)
        if "k_adh_tilde" in t.columns:
            k = t["k_adh_tilde"].to_list()
        elif "k_adh" in t.columns and a.k_s:
            k = [v / a.k_s for v in t["k_adh"]]
        else:
            p.error(f"{path}: no k_adh_tilde column (give --k-s for a table of k_adh)")
        # The ratio is `d_eff_ratio` in sweep_table.py's tables, `d_eff` in older ones.
        ratio = "d_eff_ratio" if "d_eff_ratio" in t.columns else "d_eff"

        def col(c):
            return t[c].to_list() if c in t.columns else [None] * t.height
        series.append((name, sorted(
            (x, pe, pse, d, dse, b, bse, ph, est or "ratio", bw) for x, pe, pse, d, dse, b, bse,
            ph, est, bw in zip(k, col("d_eff_paper"), col("d_eff_paper_se"), col(ratio),
                               col(ratio + "_se"), col("beta"), col("beta_se"), col("phase"),
                               col("phase_estimator"), col("beta_window")) if d is not None)))
elif len(a.runs) == 1 and is_sweep(a.runs[0]):
    pts, _ = sweep_points(a.runs[0])
    first = a.runs[0] / pts["dir"][0]
    for r in pts.iter_rows(named=True):
        rows.append((r["k_adh"], r.get("d_eff_paper"), r.get("d_eff_paper_se"), r["d_eff"],
                     r["d_eff_se"], r["beta"], r["beta_se"], r["phase"],
                     r.get("phase_estimator") or "ratio"))
    repeats = f"{min(pts['repeats'])}-{max(pts['repeats'])}" if pts.height else "0"
    if a.beta_window:
        windowed = sorted((x, b) for x, b in zip(pts["k_adh"], window_beta(a.runs[0], *a.beta_window))
                          if b is not None)
elif a.beta_window:
    p.error("--beta-window needs a sweep directory")
else:
    first = a.runs[0]
    for run in a.runs:
        prm = manifest(run)["params"]
        d = table(run, "diffusivity")
        rows.append((prm["k_adh"] / prm["k_s"], d["d_eff_paper"][0] if "d_eff_paper" in d.columns
                     else None, None, d["d_eff"][0], None, d["beta"][0], None, d["phase"][0],
                     d["phase_estimator"][0] if "phase_estimator" in d.columns else "ratio"))
    repeats = "1"
if not a.table:
    rows = sorted(r for r in rows if r[3] is not None)
    m = manifest(first)
    active = sum(s["steps"] for s in m["stages"] if s["kind"] == "active")
    paper_w = window_of(first, "paper_from_time", "paper_to_time")
    ratio_w = window_of(first, "window_from_time", "window_to_time")
    series = [("", [r + (None,) for r in rows])]
    title = f"{m['cells']} cells, {active:.3g} active steps, repeats {repeats}"
else:
    paper_w = ratio_w = None
    title = ""
everything = [r for _, rs in series for r in rs]
xmin = min((r[0] for r in everything if r[0] > 0), default=1e-4)
threshold = 0.001
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.8) if not a.table else (11, 4.4))
estimators = sorted({r[8] for r in everything})
nonpositive = []
# One marker shape per series beyond the first (the phase is the colour).
SERIES_MARKER = [None, "D", "s", "P"]
for k, (name, rows) in enumerate(series):
    x_of = [r[0] if r[0] > 0 else xmin / 3 for r in rows]
    lead = f"{name}: " if name else ""
    win = lambda w: f", lags {w}" if w else ""  # noqa: E731
    for phase, style in PHASE_STYLE.items():
        style = dict(style, **({"marker": SERIES_MARKER[k % 4]} if k else {}))
        sel = [(x, r) for x, r in zip(x_of, rows) if r[7] == phase]
        if not sel:
            continue
        xs = [x for x, _ in sel]
        paper = [(x, r) for x, r in sel if r[1] is not None and r[1] > 0]
        below = [(x, r) for x, r in sel if r[1] is not None and r[1] <= 0]
        if below:
            nonpositive.extend(x for x, _ in below)
        if paper:
            ax1.errorbar([x for x, _ in paper], [r[1] for _, r in paper],
                         yerr=[r[2] or 0 for _, r in paper], ls="none", capsize=2,
                         label=f"{lead}{phase}, paper's slope{win(paper_w)}", **style)
        open_style = dict(style, mfc="none")
        ax1.errorbar(xs, [r[3] for _, r in sel], yerr=[r[4] or 0 for _, r in sel], ls="none",
                     capsize=2, label=f"{lead}{phase}, ratio{win(ratio_w)}", **open_style)
        ax2.errorbar(xs, [r[5] for _, r in sel], yerr=[r[6] or 0 for _, r in sel], ls="none",
                     capsize=2, label=f"{lead}{phase}", **style)
    ax1.plot(x_of, [r[3] for r in rows], "-", color="grey", lw=0.6)
    ax2.plot(x_of, [r[5] for r in rows], "-", color="grey", lw=0.6)
    if a.table and a.beta_window:
        pairs = [(x, r[9]) for x, r in zip(x_of, rows) if r[9] is not None]
        lo, hi = a.beta_window
        ax2.plot([w[0] for w in pairs], [w[1] for w in pairs], "--", marker=SERIES_MARKER[k % 4]
                 or "o", mfc="none", color="k", lw=0.6, label=f"{lead}beta over lags {lo:g} to {hi:g}")
if nonpositive:
    # A slope of zero or below has no place on a log axis: marked at the bottom edge.
    positive = [v for r in everything for v in (r[1], r[3]) if v is not None and v > 0]
    lo = min(positive, default=1e-4) / 3
    ax1.plot(nonpositive, [lo] * len(nonpositive), "v", color="k", ms=8,
             label="paper's slope <= 0 (drawn at the bottom)")
    ax1.set_ylim(bottom=lo / 1.5)
ax1.set_yscale("log")
ax1.axhline(threshold, ls="--", color="grey", label="D_eff = 0.001 (the paper's boundary)")
ax1.set_xlabel("K_adh~" + (" (0 drawn at the left edge)" if any(r[0] <= 0 for r in everything)
                           else ""))
ax1.set_ylabel("D_eff (D0 = v0^2 / 2 D_r, v0 = F_mot / c)")
ax1.legend(fontsize=6, loc="lower left", title=f"phase by: {', '.join(estimators)}", title_fontsize=6)
ax2.axhline(1.0, ls=":", color="grey", label="diffusive")
if windowed:
    lo, hi = a.beta_window
    ax2.plot([w[0] for w in windowed], [w[1] for w in windowed], "s--", mfc="none", color="k",
             lw=0.6, label=f"beta over lags {lo:g} to {hi:g}")
if a.beta_cut is not None:
    ax2.axhline(a.beta_cut, ls="--", color="tab:red", lw=0.8, label=f"beta = {a.beta_cut:g}")
ax2.legend(fontsize=6)
ax2.set_xlabel("K_adh~")
ax2.set_ylabel("MSD exponent beta" + (f" (lags {ratio_w})" if ratio_w else ""))
for ax in (ax1, ax2):
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
if title:
    fig.suptitle(title, fontsize=9)
save(fig, a.out or a.runs[0] / "plots" / "deff.png")
