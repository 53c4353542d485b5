"""Fig. S8 D-E from a passive jamming sweep (scenes/passive_jamming.ron): for every pressure,
the bulk area fraction phi, phi / phi_max (phi_max: the largest mean over pressures), the bulk
mean shape index <S> and coordination number Z, with standard errors over repeats. Writes the
table as SWEEP_DIR/jamming.csv (and prints it as Markdown) and the plot: phi with the paper's
phi_max (0.883), phi/phi_max and Z against <S>, with error bars of the 95% Student-t interval
over each pressure's repeats (t(0.975, n-1) standard errors, `tools/intervals.py`; the title
gives n; most are smaller than the markers). `--table` plots a table written before instead.

Usage: plot_jamming.py SWEEP_DIR [--out FILE.png]   (default SWEEP_DIR/plots/jamming.png)
       plot_jamming.py --table jamming.csv --out FILE.png
"""
import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import polars as pl  # noqa: E402

from intervals import t975  # noqa: E402

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("sweep", type=Path, nargs="?")
p.add_argument("--table", type=Path, help="a jamming.csv written before, instead of a sweep")
p.add_argument("--out", type=Path)
a = p.parse_args()
if (a.sweep is None) == (a.table is None):
    sys.exit("give a sweep directory or --table CSV (one of them)")
if a.table is not None and a.out is None:
    sys.exit("--table needs --out")
out = a.out or a.sweep / "plots" / "jamming.png"
PAPER_PHI_MAX = 0.883  # Fig. S8


def sem(c):
    return (pl.col(c).std() / pl.col(c).count().sqrt()).alias(c + "_se")


def table():
    parts = sorted((a.sweep / "summary").glob("part-*.parquet"))
    if not parts:
        sys.exit(f"{a.sweep}: no summary/ table; run the sweep (tissue-ecs scene SCENE) to the end first")
    s = pl.read_parquet(parts).filter(pl.col("status") == "completed")
    if s.height == 0:
        sys.exit(f"{a.sweep}: no completed runs in the summary")
    return (
    s.group_by("p_tilde")
    .agg(
        pl.len().alias("repeats"),
        pl.col("bulk_area_fraction").mean().alias("phi"),
        sem("bulk_area_fraction").alias("phi_se"),
        pl.col("bulk_mean_shape_index").mean().alias("S"),
        sem("bulk_mean_shape_index").alias("S_se"),
        pl.col("bulk_mean_z").mean().alias("Z"),
        sem("bulk_mean_z").alias("Z_se"),
        pl.col("bulk_cells").mean().alias("bulk_cells"),
    )
    .sort("p_tilde")
    )


t = pl.read_csv(a.table) if a.table is not None else table()
phi_max = t["phi"].max()
t = t.with_columns(
    (pl.col("phi") / phi_max).alias("phi_over_phi_max"),
    (pl.col("phi_se") / phi_max).alias("phi_over_phi_max_se"),
)
out.parent.mkdir(parents=True, exist_ok=True)
if a.table is None:
    t.write_csv(a.sweep / "jamming.csv")
print(f"phi_max = {phi_max:.4f} (the paper: 0.883)")
print("| P~ | repeats | bulk cells | phi | phi/phi_max | <S> | Z |")
print("|---|---|---|---|---|---|---|")
for r in t.iter_rows(named=True):
    print(
        f"| {r['p_tilde']:g} | {r['repeats']} | {r['bulk_cells']:.0f} | {r['phi']:.4f} ± {r['phi_se'] or 0:.4f} "
        f"| {r['phi_over_phi_max']:.4f} | {r['S']:.4f} ± {r['S_se'] or 0:.4f} | {r['Z']:.3f} ± {r['Z_se'] or 0:.3f} |"
    )
fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(13, 3.8))
bars = dict(capsize=3, elinewidth=1)


def t95(c):
    """The 95% t-interval's half-width of column `c` from its standard error over repeats."""
    return [e * t975(n - 1) if e is not None and n > 1 else 0
            for e, n in zip(t[c + "_se"], t["repeats"])]


ns = sorted(set(t["repeats"].to_list()))
runs = f"n = {ns[0]}" if len(ns) == 1 else f"n = {ns[0]}-{ns[-1]}"
ax0.errorbar(t["S"], t["phi"], xerr=t95("S"), yerr=t95("phi"), fmt="o-", **bars)
ax0.axhline(PAPER_PHI_MAX, ls="--", color="tab:red", label=f"paper's phi_max = {PAPER_PHI_MAX}")
ax0.axhline(phi_max, ls=":", color="grey", label=f"phi_max here = {phi_max:.3f}")
ax0.axvline(3.81, ls="--", color="grey")
ax0.set_xlabel("<S> (bulk cells)")
ax0.set_ylabel("phi (bulk)")
ax0.legend(fontsize=7)
ax1.errorbar(t["S"], t["phi_over_phi_max"], xerr=t95("S"), yerr=t95("phi_over_phi_max"), fmt="o-",
             **bars)
ax1.axvline(3.81, ls="--", color="grey", label="<S> = 3.81")
ax1.axhline(1.0, ls=":", color="grey")
ax1.set_xlabel("<S> (bulk cells)")
ax1.set_ylabel("phi / phi_max")
ax1.set_title(f"error bars: 95% t-interval over the {runs} runs of each P~ (hidden where "
              "smaller than the marker)", fontsize=8)
ax1.legend(fontsize=7)
ax2.errorbar(t["S"], t["Z"], xerr=t95("S"), yerr=t95("Z"), fmt="s-", **bars)
ax2.axvline(3.81, ls="--", color="grey")
ax2.axhline(5.7, ls=":", color="grey", label="Z = 5.7 (paper)")
ax2.set_xlabel("<S> (bulk cells)")
ax2.set_ylabel("Z")
ax2.legend(fontsize=7)
fig.tight_layout()
fig.savefig(out, dpi=120)
print(out)
