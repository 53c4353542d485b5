"""Are two sets of runs of the same sweep the same physics? Per swept point and observable, each
set's mean with its Student-t 95% interval over its runs, and the difference of the means with
Welch's 95% interval (degrees of freedom by Welch-Satterthwaite, rounded down): the two agree
where that interval holds zero. Made for a change of kernel that changes bits but should not
change statistics (the same scene and seeds on two builds: after a few thousand steps the
trajectories are independent draws of the same process).

Observables: D_eff by the ratio, by the one-origin slope and by the paper's estimator
(`tools/run_table.py`'s columns), phi, <S>, Z, and the time-averaged MSD at four lags (those the
runs have: a passive sweep has no D_eff or MSD, a run shorter than the paper's window no
paper's estimate).

Either set may also be a per-run table written before (`run_table.py --csv`, such as
docs/validation/fig2_paper_runs.csv), with its MSD table beside it where one exists (the same
name with `_runs` replaced by `_msd`); so runs whose directories are gone can be compared with
new ones, such as the paper-scale runs at dt 0.001 with `fig2_paper_dt`'s at 0.0005.

With 3 points and 9 observables, 27 intervals at 95%: about one is expected to miss zero by
chance alone.

Usage: kernel_equivalence.py SWEEP_A SWEEP_B [--names A B] [--csv OUT] [--lags T1 T2 T3 T4]
"""
import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import polars as pl

from intervals import t975, t_interval

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("a", type=Path)
p.add_argument("b", type=Path)
p.add_argument("--names", nargs=2, default=["A", "B"])
p.add_argument("--csv", type=Path)
p.add_argument("--lags", nargs=4, type=float, default=[10.0, 100.0, 500.0, 1000.0],
               help="MSD lags in time units (the nearest lag of each run's table is taken)")
args = p.parse_args()

here = Path(__file__).parent


def tables(sweep):
    """The run table and the MSD table of a sweep's completed runs (`run_table.py`), or of a
    per-run table written before."""
    if sweep.suffix == ".csv":
        runs = pl.read_csv(sweep, schema_overrides={"seed": pl.Utf8})
        runs = runs.filter(pl.col("status") == "completed")
        msd = sweep.with_name(sweep.name.replace("_runs", "_msd"))
        has_msd = msd != sweep and msd.is_file()
        return runs, pl.read_csv(msd) if has_msd else pl.DataFrame()
    tmp = Path(tempfile.mkdtemp())
    runs, msd = tmp / "runs.csv", tmp / "msd.csv"
    subprocess.run([sys.executable, str(here / "run_table.py"), str(sweep), "--csv", str(runs),
                    "--msd-csv", str(msd), "--completed"], check=True, capture_output=True)
    has_msd = msd.is_file() and len(msd.read_text().splitlines()) > 1
    return (pl.read_csv(runs, schema_overrides={"seed": pl.Utf8}),
            pl.read_csv(msd) if has_msd else pl.DataFrame())


def welch(x, y):
    """Difference of the means of y and x with Welch's 95% interval; None below two of each."""
    nx, mx, sx, _, _ = t_interval(x)
    ny, my, sy, _, _ = t_interval(y)
    if sx is None or sy is None:
        return None, None, None
    vx, vy = sx * sx / nx, sy * sy / ny
    se = math.sqrt(vx + vy)
    if se == 0:
        return my - mx, my - mx, my - mx
    df = (vx + vy) ** 2 / (vx * vx / (nx - 1) + vy * vy / (ny - 1))
    h = t975(max(1, math.floor(df))) * se
    return my - mx, my - mx - h, my - mx + h


(ra, ma), (rb, mb) = tables(args.a), tables(args.b)
axis = [c for c in ra.columns if c not in ("repeat",)][0]


def msd_at(m, lag):
    """Per run (axis value, repeat) the time-averaged MSD at the table's lag nearest `lag`."""
    near = m.with_columns((pl.col("lag_time") - lag).abs().alias("off"))
    return near.sort("off").group_by([axis, "repeat"]).first().select([axis, "repeat", "msd"])


rows = []
for point in sorted(set(ra[axis].to_list()) & set(rb[axis].to_list())):
    # A run without an active stage has no D_eff and no MSD: only what its runs have.
    quantities = {name: (ra.filter(pl.col(axis) == point)[name].to_list(),
                         rb.filter(pl.col(axis) == point)[name].to_list())
                  for name in ("d_eff_ratio", "d_eff_slope", "d_eff_paper", "phi", "s", "z")
                  if name in ra.columns and name in rb.columns
                  and ra[name].null_count() < ra.height and rb[name].null_count() < rb.height}
    for lag in args.lags if ma.height and mb.height else []:
        qa, qb = msd_at(ma, lag), msd_at(mb, lag)
        quantities[f"msd({lag:g})"] = (qa.filter(pl.col(axis) == point)["msd"].to_list(),
                                       qb.filter(pl.col(axis) == point)["msd"].to_list())
    for name, (x, y) in quantities.items():
        na, mean_a, _, la, ha = t_interval(x)
        nb, mean_b, _, lb, hb = t_interval(y)
        d, dl, dh = welch(x, y)
        rows.append({axis: point, "observable": name,
                     f"n_{args.names[0]}": na, f"mean_{args.names[0]}": mean_a,
                     f"low_{args.names[0]}": la, f"high_{args.names[0]}": ha,
                     f"n_{args.names[1]}": nb, f"mean_{args.names[1]}": mean_b,
                     f"low_{args.names[1]}": lb, f"high_{args.names[1]}": hb,
                     "difference": d, "difference_low": dl, "difference_high": dh,
                     "relative": None if d is None or not mean_a else d / mean_a,
                     "agree": None if dl is None else dl <= 0 <= dh})

table = pl.DataFrame(rows)
if args.csv:
    table.write_csv(args.csv)
a, b = args.names
print(f"| {axis} | observable | {a}: mean (95% t-interval), runs | {b} | {b} - {a}, Welch 95% | agree |")
print("|---|---|---|---|---|---|")
for r in rows:
    def f(v):
        return "-" if v is None else f"{v:.4g}"
    print(f"| {r[axis]:g} | {r['observable']} | {f(r[f'mean_{a}'])} ({f(r[f'low_{a}'])}-{f(r[f'high_{a}'])}), {r[f'n_{a}']}"
          f" | {f(r[f'mean_{b}'])} ({f(r[f'low_{b}'])}-{f(r[f'high_{b}'])}), {r[f'n_{b}']}"
          f" | {f(r['difference'])} ({f(r['difference_low'])} to {f(r['difference_high'])})"
          f" | {'-' if r['agree'] is None else ('yes' if r['agree'] else 'NO')} |")
missed = sum(1 for r in rows if r["agree"] is False)
tested = sum(1 for r in rows if r["agree"] is not None)
print(f"\n{missed} of {tested} differences exclude zero at 95% (about {0.05 * tested:.1f} expected by chance)")
