"""The table behind docs/validation.md for one sweep: per point, from OUT/summary and the runs'
analysis tables, D_eff by the paper's estimator (`d_eff_paper`: slope of the one-origin MSD from
t0 over lags 5e6-1e7 iterations, null for runs shorter than the paper's) and by the ratio of the
time-averaged MSD (`d_eff_ratio`), each as the mean over the point's `n` runs with its sample
standard deviation (`_sd`) and Student-t 95% interval (`_t95_low`, `_t95_high`: mean ± t(0.975,
n-1) sd / sqrt(n), `tools/intervals.py`; none for one run) and its lag window (`paper_window`,
`ratio_window`, in time units), the slope estimate, beta (of the ensemble MSD, with the t-interval
of the runs' own betas), and the phase. `phase_paper` and `phase_ratio` are each estimator's
phase by its interval (`fluid` above the threshold, `solid` below, `on the line` where the
interval contains it), `phase` that of the estimator that decides (`phase_estimator`: the
paper's where the runs reach its window), and `phase_point` the analysis's own rule on the mean
alone; for one run `phase` is `phase_point`. `seeds` says whether the point's runs share their
seeds with runs at other points (`common`: repeat r had the same seed at every point, so the
errors of different points are correlated; `independent`; `common for k of n`), read from the
runs' manifests.

Then the means over runs of the structural observables of each run's analysis window: phi,
phi', <S>, sigma_S (the spread over cells, averaged over frames), sigma_S_time (the paper's
sigma_S, SI IV E: the spread over time of the cell-averaged S), <S>_Vor, Z, k of the k-gamma area
fit. The four shape columns (<S>, both sigma_S, <S>_Vor) are over the paper's averaging window,
active times 5000-10000 (iterations 5e6-1e7 at dt 0.001), in runs that reach it, else over the
analysis window from t0; `shape_window` says which (`tissue_plots.shape_frames`). Then the
alpha2 peak and its lag, and the area fraction at the end of the passive stage, with the standard
error over runs of phi, <S>, both sigma_S, k and the alpha2 peak (columns `_se`, empty for
one run; their 95% interval is ± t(0.975, n-1) times it). `alpha2_pooled` and `dt_star_pooled`
are the peak and its lag of alpha2 from the displacements of all repeats pooled
(`tissue_plots.pooled_alpha2`), all from the one reference frame t0 as the paper. The same from
the alpha2 averaged over time origins, over the first half of the lags (where each lag has at
least its own length of origins): `alpha2_origins` (the mean of the runs' own peaks, with
`_se`), `alpha2_origins_pooled` and `dt_star_origins_pooled`. With `--beta-window FROM TO`,
`beta_window` is the MSD exponent of the ensemble MSD over lag times FROM..TO
(`tissue_plots.window_beta`). Prints a Markdown table and writes it as CSV (default
SWEEP/plots/table.csv).

Without a sweep directory it rebuilds the interval columns of a points table written before:
`--points POINTS.csv --from-runs RUNS.csv...` from the per-run tables of `tools/run_table.py`
(seeds classified over all the runs given; also the columns that are means over the runs, with
their `_se`, and `beta_runs`, the mean of the runs' own betas, whose interval `beta_t95_*` is;
the columns that need the run directories, such as `beta` of the ensemble MSD and the pooled
alpha2, stay as the table had them, over the `n_from_directories` runs it was made from), or
`--points POINTS.csv --from-se --seeds common` from a table that holds only each point's mean, standard error and run count (`d_eff`, `d_eff_se`,
`repeats` of older tables; the ratio is renamed `d_eff_ratio`), with the seed policy stated.
"""
import argparse
import json
import sys
from pathlib import Path

import polars as pl

from intervals import from_se, t_interval
from intervals import phase as interval_phase

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("sweep", type=Path, nargs="?", help="the sweep's output directory")
p.add_argument("--csv", type=Path, help="CSV to write (default SWEEP/plots/table.csv)")
p.add_argument("--beta-window", nargs=2, type=float, metavar=("FROM", "TO"),
               help="also fit beta to the ensemble MSD over these lag times")
p.add_argument("--threshold", type=float, default=1e-3,
               help="the D_eff threshold of the phase rule (default 0.001)")
p.add_argument("--points", type=Path, help="without a sweep: a points table to rebuild")
p.add_argument("--from-runs", type=Path, nargs="+", metavar="RUNS.csv",
               help="with --points: per-run tables of tools/run_table.py")
p.add_argument("--from-se", action="store_true",
               help="with --points: from each point's mean, standard error and run count")
p.add_argument("--seeds", choices=["common", "independent"],
               help="with --from-se: the seed policy the runs had")
p.add_argument("--ratio-window", metavar="FROM-TO",
               help="with --from-se: the ratio's lag window (time units) of a table without one")
a = p.parse_args()

# The columns this script derives from the runs' D_eff and beta, in the order the tables hold
# them after the swept parameters; the other columns follow.
ESTIMATORS = ("d_eff_paper", "d_eff_ratio")
ORDER = ["n", "seeds"]
for _e, _w in zip(ESTIMATORS, ("paper_window", "ratio_window")):
    ORDER += [_e, _e + "_sd", _e + "_t95_low", _e + "_t95_high", _w]
ORDER += ["shape_window", "d_eff_slope", "beta", "beta_runs", "beta_t95_low", "beta_t95_high",
          "phase", "phase_estimator", "phase_paper", "phase_ratio", "phase_point"]
# Columns of older tables that these replace.
REPLACED = {"repeats", "d_eff_se", "d_eff_paper_se", "d_eff_ratio_se", "beta_se"}


def arrange(row, swept):
    """The row with the swept parameters first, then ORDER, then its other columns."""
    out = {c: row[c] for c in swept}
    out.update({c: row.get(c) for c in ORDER})
    out.update({c: v for c, v in row.items() if c not in out and c not in REPLACED})
    return out


def seed_sharing(groups):
    """groups: {point key: [seed, ...]} -> {point key: `common` | `independent` |
    `common for k of n`}: whether each run's seed is also a seed of a run at another point."""
    where = {}
    for key, seeds in groups.items():
        for s in seeds:
            where.setdefault(s, set()).add(key)
    out = {}
    for key, seeds in groups.items():
        if len(groups) < 2:
            out[key] = "one point"
            continue
        shared = sum(1 for s in seeds if len(where[s]) > 1)
        out[key] = ("common" if shared == len(seeds) and seeds else
                    "independent" if shared == 0 else f"common for {shared} of {len(seeds)}")
    return out


def intervals(values, beta_runs, seeds, estimator, point_phase):
    """The interval columns of one point from its runs' values {estimator: [...]}, their betas,
    its `seeds` label, the deciding estimator (`paper` or `ratio`) and the analysis's phase of
    the mean."""
    row = {"seeds": seeds}
    ns = []
    phases = {}
    for e in ESTIMATORS:
        n, m, sd, lo, hi = t_interval(values.get(e, []))
        if n:
            ns.append(n)
        row.update({e: m, e + "_sd": sd, e + "_t95_low": lo, e + "_t95_high": hi})
        phases[e] = interval_phase(lo, hi, a.threshold)
    row["n"] = max(ns, default=0)
    _, _, _, lo, hi = t_interval(beta_runs)
    row.update(beta_t95_low=lo, beta_t95_high=hi, phase_paper=phases["d_eff_paper"],
               phase_ratio=phases["d_eff_ratio"], phase_point=point_phase)
    decided = phases["d_eff_paper" if estimator == "paper" else "d_eff_ratio"]
    row["phase"] = decided if decided is not None else point_phase
    return row


# The points table's columns that are means over the runs of `tools/run_table.py`'s columns
# of the same name (those of `SE_FROM_RUNS` with their standard error over runs, `_se`), which
# `--from-runs` rebuilds; `beta_runs` is the mean of the runs' own betas (`beta` is the fit to
# the ensemble MSD). The columns of `FROM_DIRECTORIES` need the run directories: they stay as
# the table had them, over `n_from_directories` runs (the table's count before the rebuild).
MEANS_FROM_RUNS = ("d_eff_slope", "phi", "phi_prime", "z", "s", "sigma_s", "sigma_s_time", "s_vor",
                   "k_gamma", "alpha2_peak", "dt_star")
SE_FROM_RUNS = ("phi", "s", "sigma_s", "sigma_s_time", "k_gamma", "alpha2_peak")
FROM_DIRECTORIES = ("beta", "alpha2_origins", "alpha2_origins_se", "phi_passive",
                    "alpha2_pooled", "dt_star_pooled", "alpha2_origins_pooled",
                    "dt_star_origins_pooled")


def rebuild_means(row, runs):
    """Sets the MEANS_FROM_RUNS columns of `row` (and their `_se`) and `beta_runs` from `runs`
    (rows of a per-run table); a column some run lacks is left as it was."""
    for c in MEANS_FROM_RUNS + ("beta",):
        v = [r.get(c) for r in runs]
        if not v or any(x is None for x in v):
            continue
        n, m, sd, _, _ = t_interval(v)
        row["beta_runs" if c == "beta" else c] = m
        if c in SE_FROM_RUNS:
            row[c + "_se"] = None if sd is None else sd / n ** 0.5


def fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


def report(df, out):
    out.parent.mkdir(parents=True, exist_ok=True)
    df.write_csv(out)
    cols = df.columns
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in df.iter_rows():
        print("| " + " | ".join(fmt(v) for v in r) + " |")
    if "seeds" in cols and any(str(s).startswith("common") for s in df["seeds"]):
        print("\nseeds shared across points: errors of different points are correlated")
    print(f"\n{out}")


if a.sweep is None:
    # Rebuild a committed points table's interval columns.
    if a.points is None or (a.from_runs is None) == (not a.from_se):
        p.error("without a sweep directory give --points and one of --from-runs, --from-se")
    t = pl.read_csv(a.points)
    count = "n" if "n" in t.columns else "repeats"
    swept = t.columns[:t.columns.index(count)]
    if "d_eff" in t.columns and "d_eff_ratio" not in t.columns:
        t = t.rename({"d_eff": "d_eff_ratio", "d_eff_se": "d_eff_ratio_se"})
    rows = []
    if a.from_runs:
        runs = pl.concat([pl.read_csv(f, schema_overrides={"seed": pl.Utf8})
                          for f in a.from_runs], how="diagonal_relaxed")
        runs = runs.filter(pl.col("status") == "completed")
        key = lambda r: tuple(r[c] for c in swept)  # noqa: E731
        groups = {}
        for r in runs.iter_rows(named=True):
            groups.setdefault(key(r), []).append(r)
        sharing = seed_sharing({k: [r["seed"] for r in v] for k, v in groups.items()})
        for pt in t.iter_rows(named=True):
            k = key(pt)
            if k not in groups:
                sys.exit(f"{a.points}: no runs for the point {dict(zip(swept, k))}")
            rs = groups[k]
            vals = {e: [r.get(e) for r in rs] for e in ESTIMATORS}
            row = dict(pt)
            row.update(intervals(vals, [r.get("beta") for r in rs], sharing[k],
                                 pt.get("phase_estimator") or "ratio",
                                 pt.get("phase_point") or pt.get("phase")))
            rebuild_means(row, rs)
            # What needs the run directories stays as it was, over the runs it was made from.
            row["n_from_directories"] = pt.get("n_from_directories") or pt.get(count)
            if row["n_from_directories"] != row["n"]:
                print(f"{dict(zip(swept, k))}: {row['n']} runs; {', '.join(FROM_DIRECTORIES)} "
                      f"over the {row['n_from_directories']} the table was made from",
                      file=sys.stderr)
            rows.append(arrange(row, swept))
    else:
        if a.seeds is None:
            p.error("--from-se needs --seeds common|independent (the tables do not hold seeds)")
        for pt in t.iter_rows(named=True):
            n = pt[count]
            row = dict(pt)
            row["seeds"] = a.seeds
            row["n"] = n
            for e in ESTIMATORS:
                m, err, sd = pt.get(e), pt.get(e + "_se"), pt.get(e + "_sd")
                if err is None and sd is not None and n:  # a table rebuilt before
                    err = sd / n ** 0.5
                sd = err * n ** 0.5 if err is not None and n and n > 1 else None
                lo, hi = from_se(m, err, n)
                row.update({e: m, e + "_sd": sd, e + "_t95_low": lo, e + "_t95_high": hi})
            if pt.get("beta_se") is not None:
                row["beta_t95_low"], row["beta_t95_high"] = from_se(pt["beta"], pt["beta_se"], n)
            point = pt.get("phase_point") or pt.get("phase")
            row["phase_point"] = point
            row["phase_paper"] = interval_phase(row["d_eff_paper_t95_low"],
                                                row["d_eff_paper_t95_high"], a.threshold)
            row["phase_ratio"] = interval_phase(row["d_eff_ratio_t95_low"],
                                                row["d_eff_ratio_t95_high"], a.threshold)
            est = pt.get("phase_estimator") or "ratio"
            row["phase_estimator"] = est
            if a.ratio_window and not row.get("ratio_window"):
                row["ratio_window"] = a.ratio_window
            decided = row["phase_paper"] if est == "paper" else row["phase_ratio"]
            row["phase"] = decided if decided is not None else point
            rows.append(arrange(row, swept))
    report(pl.DataFrame(rows, infer_schema_length=None), a.csv or a.points)
    sys.exit(0)

from tissue_plots import pooled_alpha2, shape_frames, sweep_points, window_beta  # noqa: E402

pts, varied = sweep_points(a.sweep)
summary = pl.read_parquet(sorted((a.sweep / "summary").glob("part-*.parquet")))
# The swept parameters: the summary's columns between `run` and `repeat`.
swept = summary.columns[1:summary.columns.index("repeat")]


def read(run, table):
    parts = sorted((a.sweep / run / "analysis" / table).glob("part-*.parquet"))
    return pl.read_parquet(parts) if parts else None


def manifest(run):
    return json.loads((a.sweep / run / "manifest.json").read_text())


def passive_phi(run):
    m = manifest(run)
    end = m["stages"][0]["last_step"]
    obs = pl.read_parquet(sorted((a.sweep / run / "observables").glob("part-*.parquet")))
    row = obs.filter(pl.col("step") == end)
    return row["area_fraction"][0] if row.height else None


# The columns that also get a standard error over repeats.
SE = ("phi", "s", "sigma_s", "sigma_s_time", "k_gamma", "alpha2_peak", "alpha2_origins")


def first_half(msd):
    """The lags of an `analysis/msd` table up to half its longest, where every lag has at least
    as many time origins as its own length: the range of the origin-averaged alpha2's peak."""
    return msd.filter(pl.col("lag_time") <= msd["lag_time"].max() / 2)


def se(v):
    if len(v) < 2:
        return None
    m = sum(v) / len(v)
    return (sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v)) ** 0.5


# The swept values as the points table holds them (sweep_points replaces a swept `k_adh`, say,
# by the dimensionless group of the same name).
raw = pl.read_parquet(sorted((a.sweep / "points").glob("part-*.parquet"))).filter(
    pl.col("repeats") > 0)
point_runs = []
for point in raw.iter_rows(named=True):
    runs = summary
    for c in swept:
        runs = runs.filter(pl.col(c) == point[c])
    point_runs.append(runs.filter(pl.col("status") == "completed"))
# Seeds as each run's manifest records them (a completed run keeps its own, whatever the policy).
seeds = {k: [str(manifest(d).get("seed")) for d in r["dir"]] for k, r in enumerate(point_runs)}
sharing = seed_sharing(seeds)
rows = []
for k, (pt, point, runs) in enumerate(zip(pts.iter_rows(named=True), raw.iter_rows(named=True),
                                          point_runs)):
    vals = {c: [] for c in ["phi", "phi_prime", "s", "sigma_s", "sigma_s_time", "s_vor", "z",
                            "k_gamma", "alpha2_peak", "dt_star", "alpha2_origins", "phi_passive"]}
    windows = {"paper": None, "ratio": None}
    shape_window = None
    msds = []
    for run in runs["dir"]:
        t = read(run, "tissue")
        if t is not None and t.height:
            vals["phi"].append(t["area_fraction"].mean())
            vals["phi_prime"].append(t["area_fraction_prime"].mean())
            if t["mean_z"].null_count() < t.height:
                vals["z"].append(t["mean_z"].mean())
            t, shape_window = shape_frames(a.sweep / run, t)
            vals["s"].append(t["mean_shape_index"].mean())
            vals["sigma_s"].append(t["sigma_shape_index"].mean())
            if t.height > 1:
                vals["sigma_s_time"].append(t["mean_shape_index"].std())
            if t["mean_voronoi_shape_index"].null_count() < t.height:
                vals["s_vor"].append(t["mean_voronoi_shape_index"].mean())
        s = read(run, "shape")
        if s is not None and s.height and s["k_gamma"][0] is not None:
            vals["k_gamma"].append(s["k_gamma"][0])
        m = read(run, "msd")
        if m is not None and m.height:
            j = m["alpha2_t0"].arg_max()
            vals["alpha2_peak"].append(m["alpha2_t0"][j])
            vals["dt_star"].append(m["lag_steps"][j])
            h = first_half(m)
            vals["alpha2_origins"].append(h["alpha2"].max())
            msds.append(m)
        d = read(run, "diffusivity")
        if d is not None and d.height:
            windows["ratio"] = (d["window_from_time"][0], d["window_to_time"][0])
            if "paper_from_time" in d.columns and d["paper_from_time"][0] is not None:
                windows["paper"] = (d["paper_from_time"][0], d["paper_to_time"][0])
        ph = passive_phi(run)
        if ph is not None:
            vals["phi_passive"].append(ph)
    row = {c: point[c] for c in swept}
    window = {w: None if v is None else f"{v[0]:g}-{v[1]:g}" for w, v in windows.items()}
    estimator = pt.get("phase_estimator") or "ratio"
    # The summary's per-run values: the paper's estimator and the ratio (`d_eff`).
    per_run = {"d_eff_paper": runs["d_eff_paper"].to_list() if "d_eff_paper" in runs.columns
               else [], "d_eff_ratio": runs["d_eff"].to_list()}
    row.update(intervals(per_run, runs["beta"].to_list(), sharing[k], estimator, pt["phase"]))
    row.update(paper_window=window["paper"], ratio_window=window["ratio"],
               shape_window=shape_window, d_eff_slope=pt["d_eff_slope"], beta=pt["beta"],
               phase_estimator=estimator)
    for c, v in vals.items():
        row[c] = sum(v) / len(v) if v else None
        if c in SE:
            row[c + "_se"] = se(v)
    row["alpha2_pooled"] = row["dt_star_pooled"] = None
    row["alpha2_origins_pooled"] = row["dt_star_origins_pooled"] = None
    if msds:
        lags, a2 = pooled_alpha2(msds)
        j = max(range(len(a2)), key=lambda i: a2[i])
        row["alpha2_pooled"], row["dt_star_pooled"] = a2[j], lags[j]
        lags, a2 = pooled_alpha2(msds, suffix="")
        n = first_half(msds[0]).height
        j = max(range(min(n, len(a2))), key=lambda i: a2[i])
        row["alpha2_origins_pooled"], row["dt_star_origins_pooled"] = a2[j], lags[j]
    rows.append(arrange(row, swept))
df = pl.DataFrame(rows, infer_schema_length=None)
if a.beta_window:
    df = df.with_columns(pl.Series("beta_window", window_beta(a.sweep, *a.beta_window),
                                   dtype=pl.Float64))
report(df, a.csv or a.sweep / "plots" / "table.csv")
