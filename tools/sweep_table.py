"""The table behind docs/validation.md for one sweep: per point, from OUT/points, D_eff by the
paper's estimator (`d_eff_paper`: slope of the one-origin MSD from t0 over lags 5e6-1e7
iterations, null for runs shorter than the paper's) and by the ratio of the time-averaged MSD
(`d_eff_ratio`), each with its standard error over repeats and its lag window (`paper_window`,
`ratio_window`, in time units), the slope estimate, beta, the phase and the estimator that decided
it; then the means over repeats of the structural observables of each run's analysis window:
phi, phi', <S>, sigma_S (the spread over cells, averaged over frames), sigma_S_time (the paper's
sigma_S, SI IV E: the spread over time of the cell-averaged S), <S>_Vor, Z, k of the k-gamma area
fit. The four shape columns (<S>, both sigma_S, <S>_Vor) are over the paper's averaging window,
active times 5000-10000 (iterations 5e6-1e7 at dt 0.001), in runs that reach it, else over the
analysis window from t0; `shape_window` says which (`tissue_plots.shape_frames`). Then the
alpha2 peak and its lag, and the area fraction at the end of the passive stage, with the standard
error over repeats of phi, <S>, both sigma_S, k and the alpha2 peak (columns `_se`, empty for
one repeat). `alpha2_pooled` and `dt_star_pooled` are the peak and its lag of alpha2 from the
displacements of all repeats pooled (`tissue_plots.pooled_alpha2`), all from the one reference
frame t0 as the paper. The same from the alpha2 averaged over time origins, over the first half of
the lags (where each lag has at least its own length of origins): `alpha2_origins` (the mean of
the runs' own peaks, with `_se`), `alpha2_origins_pooled` and `dt_star_origins_pooled`. With `--beta-window FROM TO`,
`beta_window` is the MSD exponent of the ensemble MSD over lag times FROM..TO
(`tissue_plots.window_beta`). Prints a Markdown table and writes it as CSV (default
SWEEP/plots/table.csv).
"""
import argparse
import json
from pathlib import Path

import polars as pl

from tissue_plots import pooled_alpha2, shape_frames, sweep_points, window_beta

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("sweep", type=Path)
p.add_argument("--csv", type=Path)
p.add_argument("--beta-window", nargs=2, type=float, metavar=("FROM", "TO"),
               help="also fit beta to the ensemble MSD over these lag times")
a = p.parse_args()
pts, varied = sweep_points(a.sweep)
summary = pl.read_parquet(sorted((a.sweep / "summary").glob("part-*.parquet")))
# The swept parameters: the summary's columns between `run` and `repeat`.
swept = summary.columns[1:summary.columns.index("repeat")]


def read(run, table):
    parts = sorted((a.sweep / run / "analysis" / table).glob("part-*.parquet"))
    return pl.read_parquet(parts) if parts else None


def passive_phi(run):
    m = json.loads((a.sweep / run / "manifest.json").read_text())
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
rows = []
for pt, point in zip(pts.iter_rows(named=True), raw.iter_rows(named=True)):
    runs = summary
    for c in swept:
        runs = runs.filter(pl.col(c) == point[c])
    runs = runs.filter(pl.col("status") == "completed")
    vals = {k: [] for k in ["phi", "phi_prime", "s", "sigma_s", "sigma_s_time", "s_vor", "z",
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
            k = m["alpha2_t0"].arg_max()
            vals["alpha2_peak"].append(m["alpha2_t0"][k])
            vals["dt_star"].append(m["lag_steps"][k])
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
    window = {k: None if w is None else f"{w[0]:g}-{w[1]:g}" for k, w in windows.items()}
    row.update(repeats=pt["repeats"],
               d_eff_paper=pt.get("d_eff_paper"), d_eff_paper_se=pt.get("d_eff_paper_se"),
               paper_window=window["paper"],
               d_eff_ratio=pt["d_eff"], d_eff_ratio_se=pt["d_eff_se"],
               ratio_window=window["ratio"], shape_window=shape_window,
               d_eff_slope=pt["d_eff_slope"], beta=pt["beta"], beta_se=pt["beta_se"],
               phase=pt["phase"], phase_estimator=pt.get("phase_estimator", "ratio"))
    for k, v in vals.items():
        row[k] = sum(v) / len(v) if v else None
        if k in SE:
            row[k + "_se"] = se(v)
    row["alpha2_pooled"] = row["dt_star_pooled"] = None
    row["alpha2_origins_pooled"] = row["dt_star_origins_pooled"] = None
    if msds:
        lags, a2 = pooled_alpha2(msds)
        k = max(range(len(a2)), key=lambda i: a2[i])
        row["alpha2_pooled"], row["dt_star_pooled"] = a2[k], lags[k]
        lags, a2 = pooled_alpha2(msds, suffix="")
        n = first_half(msds[0]).height
        k = max(range(min(n, len(a2))), key=lambda i: a2[i])
        row["alpha2_origins_pooled"], row["dt_star_origins_pooled"] = a2[k], lags[k]
    rows.append(row)
df = pl.DataFrame(rows)
if a.beta_window:
    df = df.with_columns(pl.Series("beta_window", window_beta(a.sweep, *a.beta_window),
                                   dtype=pl.Float64))
out = a.csv or a.sweep / "plots" / "table.csv"
out.parent.mkdir(parents=True, exist_ok=True)
df.write_csv(out)


def fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


cols = df.columns
print("| " + " | ".join(cols) + " |")
print("|" + "---|" * len(cols))
for r in df.iter_rows():
    print("| " + " | ".join(fmt(v) for v in r) + " |")
print(f"\n{out}")
