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


def parse(description, default_name):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("runs", nargs="+", type=Path, help="run directories")
    p.add_argument("--out", type=Path, help=f"PNG to write (default: RUN/plots/{default_name})")
    a = p.parse_args()
    if a.out is None:
        a.out = a.runs[0] / "plots" / default_name
    return a


def manifest(run):
    return json.loads((Path(run) / "manifest.json").read_text())


def table(run, name):
    """One analysis table of a run as a polars DataFrame (exits with a message if missing)."""
    d = Path(run) / "analysis" / name
    parts = sorted(d.glob("part-*.parquet"))
    if not parts:
        sys.exit(f"{d}: no such table; run `tissue-ecs analyze {run}` first")
    return pl.read_parquet(parts)


def label(run):
    p = manifest(run)["params"]
    return f"K_adh={p['k_adh']:g}, D_r={p['d_r']:g}"


def save(fig, out):
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(out)
