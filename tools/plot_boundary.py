"""A boundary search's runs and crossing: D_eff of every run against the searched axis (log-log,
each run's own error over cells as a bar, fluid dots and solid triangles), the threshold, the
local line's crossing and its interval (shaded, at the search's level) and the runs the fit used.
For a search that traces a line (`boundary.line`), a second panel draws the crossings with their
intervals against the line's axis, over a grid's phase diagram when `--grid POINTS.csv` gives one
(a CSV of tools/sweep_table.py's columns: the two swept parameters first, then `phase`).

Reads OUT/boundary/runs and OUT/boundary/crossings (docs/output.md, "Boundary searches").

Usage: plot_boundary.py OUT [--out FILE.png] [--grid POINTS.csv]
"""
import argparse
import sys
from pathlib import Path

import polars as pl

from tissue_plots import plt, save


def read(out: Path, table: str) -> pl.DataFrame:
    files = sorted((out / "boundary" / table).glob("*.parquet"))
    if not files:
        sys.exit(f"{out}: no boundary/{table} table; is it a boundary search's directory?")
    return pl.concat([pl.read_parquet(f) for f in files], how="diagonal_relaxed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--out", dest="png", type=Path)
    ap.add_argument("--grid", type=Path)
    a = ap.parse_args()
    runs = read(a.out, "runs")
    crossings = read(a.out, "crossings")
    axis = crossings["axis"][0].split(".")[-1]
    estimator = crossings["estimator"][0]
    threshold = crossings["threshold"][0]
    level = crossings["level"][0]
    value, se = ("d_eff", "d_eff_se_cells") if estimator == "ratio" else (
        "d_eff_paper", "d_eff_paper_se_cells")
    line_cols = [c for c in runs.columns if c not in {
        "run", "crossing", "round", axis, "seed", "status", "d_eff", "d_eff_se_cells",
        "d_eff_paper", "d_eff_paper_se_cells", "phase", "estimator", "cpu_hours", "why", "dir"}]
    line = line_cols[0] if line_cols else None
    panels = 2 if line else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.4 * panels, 4.8), squeeze=False)
    ax = axes[0][0]
    done = runs.filter(pl.col(value).is_not_null())
    groups = done.partition_by("crossing", maintain_order=True) if len(done) else []
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, g in enumerate(groups):
        j = g["crossing"][0]
        c = colours[k % len(colours)]
        label = f"{line} = {g[line][0]:g}" if line else None
        for phase, marker in (("fluid", "o"), ("solid", "^")):
            p = g.filter(pl.col("phase") == phase)
            if len(p):
                # One legend entry per crossing, on whichever phase it has first.
                ax.errorbar(p[axis], p[value], yerr=p[se].fill_null(0.0), fmt=marker, color=c,
                            ms=5, capsize=2, lw=0.8, label=label)
                label = None
        row = crossings.filter(pl.col("crossing") == j)
        if len(row) and row["low"][0] is not None and row["high"][0] is not None:
            ax.axvspan(row["low"][0], row["high"][0], color=c, alpha=0.15)
        if len(row) and row["estimate"][0] is not None:
            ax.axvline(row["estimate"][0], color=c, lw=1, ls="--")
    ax.axhline(threshold, color="k", lw=0.8, ls=":")
    if len(done):
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel(axis)
    ax.set_ylabel(f"D_eff ({estimator}), bar: the run's error over cells")
    ax.set_title(f"runs (dots fluid, triangles solid); shaded: {level:.0%} interval", fontsize=9)
    if line:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        ax2 = axes[0][1]
        if a.grid:
            grid = pl.read_csv(a.grid)
            gx, gy = grid.columns[0], grid.columns[1]
            # The grid's axes: the line's on x, the searched axis on y.
            if gx == axis:
                gx, gy = gy, gx
            for phase, marker in (("fluid", "o"), ("solid", "^")):
                p = grid.filter(pl.col("phase").str.starts_with(phase))
                ax2.scatter(p[gx], p[gy], marker=marker, s=18, color="0.6",
                            label=f"grid: {phase}")
        ok = crossings.filter(pl.col("estimate").is_not_null())
        lo = (ok["estimate"] - ok["low"].fill_null(ok["estimate"])).to_list()
        hi = (ok["high"].fill_null(ok["estimate"]) - ok["estimate"]).to_list()
        ax2.errorbar(ok[line], ok["estimate"], yerr=[lo, hi], fmt="s-", color="C3", capsize=3,
                     label=f"crossing, {level:.0%} interval")
        for r in ok.iter_rows(named=True):
            ax2.annotate(f"{r['status']}, {r['runs']} runs", (r[line], r["estimate"]),
                         fontsize=6, xytext=(3, 3), textcoords="offset points")
        # A crossing that failed (a bracket that does not bracket, say) has no estimate: marked
        # at its nearest run to the line's answer, with its status.
        for r in crossings.filter(pl.col("estimate").is_null() & (pl.col("status") == "failed")).iter_rows(named=True):
            its = done.filter(pl.col("crossing") == r["crossing"])
            if len(its):
                y = its[axis].min()
                ax2.scatter([r[line]], [y], marker="x", s=40, color="C3")
                ax2.annotate(f"failed, {r['runs']} runs: no crossing in the bracket", (r[line], y),
                             fontsize=6, xytext=(3, 3), textcoords="offset points")
        if len(ok) or a.grid:
            ax2.set_xscale("log")
            ax2.set_yscale("log")
            ax2.legend(fontsize=7)
        if not len(ok):
            ax2.text(0.5, 0.5, "no crossing located yet", transform=ax2.transAxes,
                     ha="center", va="center")
        ax2.set_xlabel(line)
        ax2.set_ylabel(axis)
        ax2.set_title("the line: one crossing per value", fontsize=9)
    fig.suptitle(f"boundary search {a.out.name}: D_eff = {threshold:g} by the {estimator}",
                 fontsize=10)
    save(fig, a.png or a.out / "plots" / "boundary.png")


if __name__ == "__main__":
    main()
