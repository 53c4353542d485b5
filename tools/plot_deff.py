"""Fig. 2D-E: effective diffusivity D_eff (log scale, with the fluid threshold) and MSD exponent
beta against K_adh~ = K_adh / K_s. Takes a sweep directory (each point's mean over its runs) or
run directories. D_eff is drawn by each estimator the runs have, named with its lag window: the
paper's (slope of the MSD from t0 over lags 5e6-1e7 iterations, filled markers; only for runs as
long as the paper's) and the ratio MSD / (4 D0 dt) of the time-averaged MSD (open markers).
Error bars are Student-t 95% intervals over each point's n runs (`tools/intervals.py`; none for
one run); a bar whose low end is at or below zero runs to the bottom edge of the log axis.
Markers by each estimator's phase from its interval: fluid blue dots, solid red triangles,
`on the line` (the interval contains 0.001) purple diamonds. The title gives the size, length
and runs per point. For a sweep, `--beta-window FROM TO` adds beta fitted to the ensemble MSD
over those lag times (open squares), and `--beta-cut B` draws a cut such as Fig. S10D's 0.2.
The x axis is logarithmic (a point at K_adh~ = 0 is drawn at the left edge and said so). Points
are joined only in series of three or more (two points joined would draw a crossing never
measured).

`--table CSV LABEL` (repeatable) draws point tables written before (docs/validation/ holds the
shipped sweeps') instead of directories, each as a series named LABEL, which should give the
size, length, runs and lag window; K_adh~ is the `k_adh_tilde` column, or `k_adh` over
`--k-s`. The intervals are the table's `_t95_low`/`_t95_high` columns, else mean ± t(0.975, n-1)
times its `_se` column over `n` (or `repeats`) runs; with `--beta-window FROM TO` the table's
`beta_window` column is beta over those lags. Where a table has `beta_runs` (the mean of the
runs' own betas, `tools/sweep_table.py --from-runs`), beta is drawn as that mean with the
t-interval of the same runs. `--ylabel` names the estimator, size and window where the tables
do not."""
import argparse
from pathlib import Path

from matplotlib.ticker import NullFormatter

from intervals import from_se, t_interval
from intervals import phase as interval_phase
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
p.add_argument("--ylabel", help="the D_eff axis label (default: from the estimators and windows)")
p.add_argument("--threshold", type=float, default=1e-3, help="the phase threshold (0.001)")
a = p.parse_args()
if bool(a.runs) == bool(a.table):
    p.error("give a sweep directory, run directories, or --table (one of them)")
if a.table and a.out is None:
    p.error("--table needs --out")
threshold = a.threshold
STYLE = dict(PHASE_STYLE, **{"on the line": dict(marker="D", color="tab:purple")})


def window_of(run, lo, hi):
    d = table(run, "diffusivity")
    if d is None or lo not in d.columns or d[lo][0] is None:
        return None
    return f"{d[lo][0]:g}-{d[hi][0]:g}"


def estimate(mean, lo, hi, point_phase, beta=False):
    """One estimate at one point: (mean, low, high, phase by the interval of D_eff, else the
    point's; for beta the point's)."""
    if mean is None:
        return None
    return (mean, lo, hi, point_phase if beta else
            interval_phase(lo, hi, threshold) or point_phase)


# Per point: (K_adh~, paper's estimate, the ratio's, beta estimate, n, beta over the window)
windowed = []  # (K_adh~, beta over --beta-window)
series = []
windows = {"paper": set(), "ratio": set()}
if a.table:
    import polars as pl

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
        count = "n" if "n" in t.columns else "repeats"
        for w, c in (("paper", "paper_window"), ("ratio", "ratio_window")):
            if c in t.columns:
                windows[w].update(v for v in t[c].to_list() if v)
        rows = []
        for x, r in zip(k, t.iter_rows(named=True)):
            n = r.get(count) or 1

            def est(c, beta=False):
                m = r.get(c)
                # beta's interval is over the runs' own betas: their mean goes with it.
                if c == "beta" and r.get("beta_runs") is not None:
                    m = r["beta_runs"]
                if c + "_t95_low" in r:
                    lo, hi = r[c + "_t95_low"], r[c + "_t95_high"]
                else:
                    lo, hi = from_se(m, r.get(c + "_se"), n)
                return estimate(m, lo, hi, r.get("phase_point") or r.get("phase"), beta)
            if r.get(ratio) is None:
                continue
            rows.append((x, est("d_eff_paper"), est(ratio), est("beta", True), n,
                         r.get("beta_window")))
        series.append((name, sorted(rows, key=lambda q: q[0])))
    title = ""
else:
    if len(a.runs) == 1 and is_sweep(a.runs[0]):
        import polars as pl

        sweep = a.runs[0]
        pts, _ = sweep_points(sweep)
        summary = pl.read_parquet(sorted((sweep / "summary").glob("part-*.parquet")))
        swept = summary.columns[1:summary.columns.index("repeat")]
        raw = pl.read_parquet(sorted((sweep / "points").glob("part-*.parquet"))).filter(
            pl.col("repeats") > 0)
        first = sweep / pts["dir"][0]
        rows, ns = [], []
        for r, point in zip(pts.iter_rows(named=True), raw.iter_rows(named=True)):
            runs = summary.filter(pl.col("status") == "completed")
            for c in swept:
                runs = runs.filter(pl.col(c) == point[c])

            def est(col, mean, beta=False):
                _, m, _, lo, hi = t_interval(runs[col].to_list() if col in runs.columns else [])
                return estimate(mean if mean is not None else m, lo, hi, r["phase"], beta)
            n = runs.height
            ns.append(n)
            rows.append((r["k_adh"], est("d_eff_paper", r.get("d_eff_paper")),
                         est("d_eff", r["d_eff"]), est("beta", r["beta"], True), n, None))
        runs_text = f"{min(ns)}-{max(ns)}" if ns and min(ns) != max(ns) else str(ns[0] if ns else 0)
        if a.beta_window:
            windowed = sorted((x, b) for x, b in zip(pts["k_adh"],
                                                     window_beta(sweep, *a.beta_window))
                              if b is not None)
    elif a.beta_window:
        p.error("--beta-window needs a sweep directory")
    else:
        first = a.runs[0]
        rows = []
        for run in a.runs:
            prm = manifest(run)["params"]
            d = table(run, "diffusivity")
            ph = d["phase"][0]
            rows.append((prm["k_adh"] / prm["k_s"],
                         estimate(d["d_eff_paper"][0], None, None, ph)
                         if "d_eff_paper" in d.columns else None,
                         estimate(d["d_eff"][0], None, None, ph),
                         estimate(d["beta"][0], None, None, ph, True), 1, None))
        runs_text = "1"
    rows = sorted((r for r in rows if r[2] is not None), key=lambda q: q[0])
    m = manifest(first)
    active = sum(s["steps"] for s in m["stages"] if s["kind"] == "active")
    for w, (lo, hi) in (("paper", ("paper_from_time", "paper_to_time")),
                        ("ratio", ("window_from_time", "window_to_time"))):
        got = window_of(first, lo, hi)
        if got:
            windows[w].add(got)
    series = [("", rows)]
    title = f"{m['cells']} cells, {active:.3g} active steps, {runs_text} runs per point"
everything = [r for _, rs in series for r in rs]
ns = sorted({r[4] for r in everything})
xmin = min((r[0] for r in everything if r[0] > 0), default=1e-4)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 6.2))
# The bottom of the D_eff axis: below every positive estimate and low end.
positive = [v for r in everything for e in (r[1], r[2]) if e for v in (e[0], e[1]) if v and v > 0]
floor = min(positive, default=1e-4) / 3
# One marker shape per series beyond the first (the phase is the colour).
SERIES_MARKER = [None, "s", "P", "X"]
nonpositive = []
cut = False
for k, (name, rows) in enumerate(series):
    x_of = [r[0] if r[0] > 0 else xmin / 3 for r in rows]
    lead = f"{name}: " if name else ""
    for which, col, filled in (("paper's slope", 1, True), ("ratio", 2, False)):
        for phase, style in STYLE.items():
            style = dict(style, **({"marker": SERIES_MARKER[k % 4]} if k else {}))
            if not filled:
                style["mfc"] = "none"
            sel = [(x, r[col]) for x, r in zip(x_of, rows) if r[col] and r[col][3] == phase]
            if col == 1:
                nonpositive.extend(x for x, e in sel if e[0] <= 0)
            sel = [(x, e) for x, e in sel if e[0] > 0]
            if not sel:
                continue
            ys = [e[0] for _, e in sel]
            low = [e[0] - max(e[1], floor) if e[1] is not None else 0 for _, e in sel]
            high = [e[2] - e[0] if e[2] is not None else 0 for _, e in sel]
            ax1.errorbar([x for x, _ in sel], ys, yerr=[low, high], ls="none", capsize=2,
                         label=f"{lead}{phase}, {which}", **style)
    for phase, style in STYLE.items():
        style = dict(style, **({"marker": SERIES_MARKER[k % 4]} if k else {}))
        # beta coloured by the point's phase: the paper's estimator's where the runs have it.
        sel = [(x, r) for x, r in zip(x_of, rows) if r[3] and (r[1] or r[2])[3] == phase]
        if not sel:
            continue
        bl = [r[3][0] - r[3][1] if r[3][1] is not None else 0 for _, r in sel]
        bh = [r[3][2] - r[3][0] if r[3][2] is not None else 0 for _, r in sel]
        cut = cut or any(r[3][1] is not None and (r[3][1] < -0.1 or r[3][2] > 1.7) for _, r in sel)
        ax2.errorbar([x for x, _ in sel], [r[3][0] for _, r in sel], yerr=[bl, bh], ls="none",
                     capsize=2, label=f"{lead}{phase}", **style)
    if len(rows) >= 3:
        ax1.plot(x_of, [r[2][0] for r in rows], "-", color="grey", lw=0.6)
        ax2.plot(x_of, [r[3][0] for r in rows], "-", color="grey", lw=0.6)
    if a.table and a.beta_window:
        pairs = [(x, r[5]) for x, r in zip(x_of, rows) if r[5] is not None]
        lo, hi = a.beta_window
        ax2.plot([w[0] for w in pairs], [w[1] for w in pairs], ls="--" if len(pairs) >= 3 else "none",
                 marker=SERIES_MARKER[k % 4] or "o", mfc="none", color="k", lw=0.6,
                 label=f"{lead}beta over lags {lo:g} to {hi:g} (one fit to the runs' mean MSD)")
if nonpositive:
    # A slope of zero or below has no place on a log axis: marked at the bottom edge.
    ax1.plot(nonpositive, [floor] * len(nonpositive), "v", color="k", ms=8,
             label="paper's slope <= 0 (drawn at the bottom)")
ax1.axhline(threshold, ls="--", color="grey", label=f"D_eff = {threshold:g} (the paper's boundary)")
ax1.set_yscale("log")
tops = [v for r in everything for e in (r[1], r[2]) if e for v in (e[0], e[2]) if v]
ax1.set_ylim(floor / 1.5, max(tops + [threshold]) * 1.5)
ax1.set_xlabel("K_adh~" + (" (0 drawn at the left edge)" if any(r[0] <= 0 for r in everything)
                           else ""))


def names(w):
    return ", ".join(sorted(windows[w]))


if a.ylabel:
    ylabel = a.ylabel
else:
    parts = []
    if any(r[1] for r in everything):
        parts.append("paper's slope" + (f" (lags {names('paper')})" if windows["paper"] else ""))
    parts.append("ratio" + (f" (lags {names('ratio')})" if windows["ratio"] else ""))
    ylabel = "D_eff by the " + " and ".join(parts) + (f"\n{title}" if title else "")
ax1.set_ylabel(ylabel, fontsize=8)
n_text = f"{ns[0]}-{ns[-1]}" if len(ns) > 1 else str(ns[0] if ns else 1)
bars = (f"error bars: 95% t-interval over the n = {n_text} runs of each point"
        if ns and ns[-1] > 1 else "one run per point: no error bars")
# Legends below the panels, where they hide no point.
ax1.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.14),
           title=bars + ("\n(a bar to the bottom edge: its interval reaches D_eff <= 0)"
                         if any(r[c] and r[c][1] is not None and r[c][1] <= floor
                                for r in everything for c in (1, 2)) else "")
           + "\nD0 = v0^2 / 2 D_r, v0 = F_mot / c", title_fontsize=6)
ax2.axhline(1.0, ls=":", color="grey", label="diffusive")
if windowed:
    lo, hi = a.beta_window
    ax2.plot([w[0] for w in windowed], [w[1] for w in windowed], "s", mfc="none", color="k",
             ls="--" if len(windowed) >= 3 else "none", lw=0.6,
             label=f"beta over lags {lo:g} to {hi:g} (one fit to the runs' mean MSD)")
if a.beta_cut is not None:
    ax2.axhline(a.beta_cut, ls="--", color="tab:red", lw=0.8, label=f"beta = {a.beta_cut:g}")
if cut:
    ax2.set_ylim(-0.1, 1.7)
ax2.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.14),
           title=bars.replace("error bars", "bars") + (" (cut at the panel's edge)" if cut else ""),
           title_fontsize=6)
ax2.set_xlabel("K_adh~")
ax2.set_ylabel("MSD exponent beta" + (f" (lags {names('ratio')})" if windows["ratio"] else ""))
for ax in (ax1, ax2):
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
if title and not a.table:
    fig.suptitle(title, fontsize=9)
save(fig, a.out or a.runs[0] / "plots" / "deff.png")
