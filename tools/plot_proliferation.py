"""A growing tissue (scene `proliferation`, docs/model.md 8) over time, one line per run: the
cell count against the free-growth law, the area fraction phi, the mean shape index <S>, and the
cells' mobility MSD(lag) / (4 D0 lag) over the cells alive across each lag, a short-time
stand-in for D_eff (docs/model.md 6.1: the ratio estimator over one lag) with the paper's
fluid-solid threshold 0.001.

The free-growth law: with every first cell at a random point of its cycle, the expected count
is N0 2^floor(s) (1 + s - floor(s)), s = t g / ln(divide_ratio); until the cells are
crowded it checks the law's rate. Prints per run: the count over the law at one, two and three
cycles, the count and phi at the end, and the mobility in the first and the last quarter of the
active stage.

Usage: plot_proliferation.py RUN [RUN ...] [--out FILE.png] [--lag STEPS] [--table FILE.csv]
       (default out: FIRST/plots/proliferation.png; default lag 20000 steps)
"""
import argparse
import math
import sys
from pathlib import Path

import polars as pl

from tissue_plots import label, manifest, plt, save

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("runs", nargs="+", type=Path)
p.add_argument("--out", type=Path)
p.add_argument("--lag", type=int, default=20_000, help="lag of the mobility (steps)")
p.add_argument("--table", type=Path, help="also write the printed summary as CSV")
a = p.parse_args()


def parts(run, name):
    files = sorted((run / name).glob("part-*.parquet"))
    if not files:
        sys.exit(f"{run}/{name}: no such table")
    return pl.read_parquet(files)


def mobility(cells, lag, d0, dt):
    """Per start step t: mean over cells present at t and t + lag of |r(t + lag) - r(t)|^2,
    divided by 4 D0 lag dt. Ids are never reused, so a cell present at both ends lived across."""
    steps = sorted(cells["step"].unique().to_list())
    have = set(steps)
    rows = []
    for t in steps:
        if t + lag not in have:
            continue
        a0 = cells.filter(pl.col("step") == t).select("cell", "x", "y")
        a1 = cells.filter(pl.col("step") == t + lag).select("cell", pl.col("x").alias("x1"),
                                                             pl.col("y").alias("y1"))
        j = a0.join(a1, on="cell")
        if j.height == 0:
            continue
        msd = ((j["x1"] - j["x"]) ** 2 + (j["y1"] - j["y"]) ** 2).mean()
        rows.append((t, msd / (4 * d0 * lag * dt), j.height))
    return rows


fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
colours = ["tab:blue", "tab:red", "tab:green", "0.3"]
print("| run | count / law at 1, 2, 3 cycles | cells at end | phi at end | "
      f"MSD/(4 D0 lag), lag {a.lag}: first quarter | last quarter |")
print("|---|---|---|---|---|---|")
summary = []
for k, run in enumerate(a.runs):
    m = manifest(run)
    scene = m["scene"]
    growth = scene.get("growth")
    if not growth:
        sys.exit(f"{run}: the scene has no growth section")
    dt, d0 = m["params"]["dt"], m["params"]["f_mot"] ** 2 / m["params"]["drag"] ** 2 / (2 * m["params"]["d_r"])
    active = [s for s in m["stages"] if s["kind"] == "active"]
    start = active[0]["first_step"] - 1
    end = active[-1]["last_step"]
    colour = colours[k % len(colours)]
    name = f"{label(run)} ({m['box_kind']})"
    cells = parts(run, "cells")
    count = cells.group_by("step").len().sort("step")
    t = [(s - start) * dt for s in count["step"]]
    axes[0].plot(t, count["len"], color=colour, lw=1.2, label=name)
    # The law for free growth from the first cells' random starts.
    n0 = count["len"][0]
    ratio = growth.get("divide_ratio", 2.0)
    period = math.log(ratio) / growth["rate"]
    check = growth.get("check_every", 100) * dt

    def law(time):
        s = max(time, 0.0) / period
        return n0 * 2 ** math.floor(s) * (1 + s - math.floor(s))

    at = {c: next((n for x, n in zip(t, count["len"]) if x >= c * period), None) for c in (1, 2, 3)}
    ts = [x for x in t if x >= 0 and law(x) <= 3 * max(count["len"])]
    axes[0].plot(ts, [law(x) for x in ts], color=colour, lw=0.8, ls="--",
                 label=f"free growth, cycle {period:g} (+ checks of {check:g})")
    o = parts(run, "observables").sort("step")
    to = [(s - start) * dt for s in o["step"]]
    axes[1].plot(to, o["area_fraction"], color=colour, lw=1.0, label=name)
    axes[2].plot(to, o["mean_shape_index"], color=colour, lw=1.0, label=name)
    mob = mobility(cells, a.lag, d0, dt)
    if mob:
        axes[3].semilogy([(r[0] - start) * dt for r in mob], [r[1] for r in mob], color=colour,
                         lw=1.0, marker=".", ms=3, label=name)
    quarter = (end - start) // 4
    first = [r[1] for r in mob if start <= r[0] < start + quarter]
    last = [r[1] for r in mob if r[0] >= end - quarter - a.lag]
    mean = lambda v: f"{sum(v) / len(v):.3g}" if v else "-"  # noqa: E731
    ratios = ", ".join(f"{at[c] / law(c * period):.2f}" if at[c] else "-" for c in (1, 2, 3))
    print(f"| {name} | {ratios} | {count['len'][-1]} | {o['area_fraction'][-1]:.3f} | "
          f"{mean(first)} | {mean(last)} |")
    summary.append({"run": name, "box": m["box_kind"],
                    "k_adh_tilde": m["params"]["k_adh"] / m["params"]["k_s"],
                    **{f"count_over_law_cycle{c}": at[c] / law(c * period) if at[c] else None
                       for c in (1, 2, 3)},
                    "cells_at_end": count["len"][-1], "phi_at_end": o["area_fraction"][-1],
                    "lag_steps": a.lag, "mobility_first_quarter": mean(first),
                    "mobility_last_quarter": mean(last)})
axes[0].set_yscale("log")
axes[0].set_ylabel("cells")
axes[1].set_ylabel("area fraction phi")
axes[2].set_ylabel("mean shape index <S>")
axes[2].axhline(3.81, color="0.5", lw=0.8, ls=":", label="3.81")
axes[3].set_ylabel(f"MSD(lag) / (4 D0 lag), lag {a.lag * dt:g}")
axes[3].axhline(1e-3, color="0.5", lw=0.8, ls=":", label="0.001 (the paper's threshold)")
for ax in axes:
    ax.set_xlabel("time since the active stage began")
    ax.legend(fontsize=7)
fig.suptitle("A tissue growing to confluence: count, phi, <S> and mobility (cells alive across each lag)")
save(fig, a.out or a.runs[0] / "plots" / "proliferation.png")
if a.table:
    pl.DataFrame(summary).write_csv(a.table)
    print(a.table)
