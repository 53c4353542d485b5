"""Shared helpers of the tools/ plotting scripts: read a tissue-ecs run's analysis tables with
polars, label runs by their parameters, and save a figure.

Every script takes one or more run directories (analysed with `tissue-ecs analyze`, or run with
an `analysis` section in the scene) and `--out FILE.png`.
"""
import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
import polars as pl  # noqa: E402


# The subdirectory of a run that `table` reads (`parse`'s `--analysis`).
ANALYSIS = "analysis"


def parse(description, default_name):
    global ANALYSIS
    p = argparse.ArgumentParser(description=description)
    p.add_argument("runs", nargs="+", type=Path, help="run directories")
    p.add_argument("--out", type=Path, help=f"PNG to write (default: RUN/plots/{default_name})")
    p.add_argument("--analysis", default=ANALYSIS, metavar="NAME",
                   help="the run's subdirectory of analysis tables, as `tissue-ecs analyze RUN "
                        "--out RUN/NAME` wrote it (default: analysis)")
    a = p.parse_args()
    ANALYSIS = a.analysis
    if a.out is None:
        a.out = a.runs[0] / "plots" / default_name
    return a


def manifest(run):
    return json.loads((Path(run) / "manifest.json").read_text())


def table(run, name):
    """One analysis table of a run as a polars DataFrame (exits with a message if missing)."""
    d = Path(run) / ANALYSIS / name
    parts = sorted(d.glob("part-*.parquet"))
    if not parts:
        sys.exit(f"{d}: no such table; run `tissue-ecs analyze {run}` first")
    return pl.read_parquet(parts)


def label(run):
    """The run's dimensionless adhesion and noise, as the paper's legends give them."""
    p = manifest(run)["params"]
    k, d = TILDE["k_adh"][1](p), TILDE["d_r"][1](p)
    return f"K_adh~={k:.2g}, D_r~={d:.2g}"


def save(fig, out):
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(out)


# The paper's phase markers (Fig. 2-3): fluid blue dots, solid red triangles.
PHASE_STYLE = {"fluid": dict(marker="o", color="tab:blue"),
               "solid": dict(marker="^", color="tab:red")}

# The dimensionless groups of docs/model.md 1.1, from a run's resolved (dimensional) parameters.
TILDE = {
    "k_adh": ("K_adh~", lambda p: p["k_adh"] / p["k_s"]),
    "p": ("P~", lambda p: p["pressure"] / p["k_s"]),
    "d_r": ("D_r~", lambda p: p["d_r"] * p["drag"] / p["k_s"]),
    "v0": ("v0~", lambda p: p["f_mot"] / (p["k_s"] * p["l0"])),
}
# A swept column's name (the scene path's last field) -> the group it sets.
SWEPT = {
    "k_adh": "k_adh", "k_adh_tilde": "k_adh",
    "pressure": "p", "p_tilde": "p",
    "d_r": "d_r", "d_r_tilde": "d_r",
    "f_mot": "v0", "v0_tilde": "v0",
}


def sweep_points(sweep):
    """The `points` table of a sweep directory (one row per point with a completed run: ensemble
    D_eff, beta, phase),
    with a column per dimensionless group (`k_adh`, `p`, `d_r`, `v0`) from the point's first run,
    and the list of the groups the sweep varies."""
    sweep = Path(sweep)
    parts = sorted((sweep / "points").glob("part-*.parquet"))
    if not parts:
        sys.exit(f"{sweep}/points: no such table; run the sweep (or `tissue-ecs scene SWEEP "
                 f"--out {sweep} --summarize`) first")
    # Points without a completed run (a sweep still going) have no parameters to read.
    pts = pl.read_parquet(parts).filter(pl.col("repeats") > 0)
    groups = {g: [] for g in TILDE}
    for d in pts["dir"]:
        p = manifest(sweep / d)["params"]
        for g, (_, f) in TILDE.items():
            groups[g].append(f(p))
    varied = [SWEPT[c] for c in pts.columns if c in SWEPT]
    return pts.with_columns(pl.Series(g, v) for g, v in groups.items()), varied


# The paper's averaging window for <S> and sigma_S (SI IV E): iterations 5e6 to 1e7 of the
# active run at its dt = 0.001, as times from the active stage's start so any dt gets the same.
SHAPE_WINDOW = (5000.0, 10000.0)


def shape_frames(run, tissue):
    """The rows of a run's `analysis/tissue` table over which the paper averages the shape
    index: active times SHAPE_WINDOW when the run's active stage reaches the window's end, else
    every row (the analysis window from t0). Returns the rows and the window's label, in time
    units from the active stage's start ("5000-10000"), or "t0-end"."""
    m = manifest(run)
    active = [s for s in m["stages"] if s["kind"] == "active"]
    if not active or tissue.height == 0:
        return tissue, "t0-end"
    start, dt = active[0]["first_step"] - 1, m["params"]["dt"]
    time = (pl.col("step") - start) * dt
    end = (active[-1]["last_step"] - start) * dt
    # Relative slack for times built from step counts times dt.
    if end < SHAPE_WINDOW[1] * (1 - 1e-9):
        return tissue, "t0-end"
    w = tissue.filter((time >= SHAPE_WINDOW[0] * (1 - 1e-9)) & (time <= SHAPE_WINDOW[1] * (1 + 1e-9)))
    return w, f"{SHAPE_WINDOW[0]:g}-{SHAPE_WINDOW[1]:g}"


def is_sweep(path):
    return (Path(path) / "points").is_dir()


def pooled_alpha2(msds, suffix="_t0"):
    """The non-Gaussian parameter of the displacements pooled over runs of one sweep point (same
    cell count and lags), from each run's `analysis/msd` table: a run's <dr^2> is `msd` and its
    <dr^4> is 2 (alpha2 + 1) msd^2, both averaged over the runs, then alpha2 = <dr^4> /
    (2 <dr^2>^2) - 1 as in docs/output.md. `suffix` "_t0" takes the single reference frame t0 (as
    the paper), "" the average over origins. Returns the lags (steps) and alpha2 at each, over the
    lags every run has."""
    n = min(m.height for m in msds)
    lags = msds[0]["lag_steps"][:n].to_list()
    for m in msds:
        if m["lag_steps"][:n].to_list() != lags:
            raise ValueError("pooled_alpha2: the runs' lags differ")
    out = []
    for i in range(n):
        m2 = [m["msd" + suffix][i] for m in msds]
        m4 = [2 * (m["alpha2" + suffix][i] + 1) * v * v for m, v in zip(msds, m2)]
        r2, r4 = sum(m2) / len(m2), sum(m4) / len(m4)
        out.append(r4 / (2 * r2 * r2) - 1 if r2 > 0 else float("nan"))
    return lags, out


def window_beta(sweep, lo, hi):
    """Per point of a sweep, the MSD exponent fitted (least squares in log-log) to the ensemble
    MSD of `points_msd` over lag times lo..hi, in `points` order (None where fewer than two lags
    fall in the window)."""
    sweep = Path(sweep)
    curves = pl.read_parquet(sorted((sweep / "points_msd").glob("part-*.parquet")))
    points = pl.read_parquet(sorted((sweep / "points").glob("part-*.parquet")))["point"]
    out = []
    for k in points:
        c = curves.filter((pl.col("point") == k) & (pl.col("lag_time") >= lo)
                          & (pl.col("lag_time") <= hi) & (pl.col("msd") > 0))
        if c.height < 2:
            out.append(None)
            continue
        x, y = c["lag_time"].log(), c["msd"].log()
        mx, my = x.mean(), y.mean()
        out.append(((x - mx) * (y - my)).sum() / ((x - mx) ** 2).sum())
    return out
