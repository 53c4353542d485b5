"""Reads an export of `tissue-ecs export RUN --vtk OUT` back with VTK's own XML reader and checks
it against the run's tables: the time series' steps and times, one polygon per cell through its
beads (wrapped whole by a multiple of the box side), the per-cell fields against `cells`,
`lineage` and `analysis/cell_structure`, mobility against the centres' paths, and each bond's
tension against the bead positions. With --images, every copy is its cell moved by whole box
sides and meets the box.

usage: check_vtk.py RUN OUT [--images] [--every K]
Prints `ok N frames` and exits 0, or raises."""
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import polars as pl
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

run, out = Path(sys.argv[1]), Path(sys.argv[2])
images = "--images" in sys.argv
every = int(sys.argv[sys.argv.index("--every") + 1]) if "--every" in sys.argv else 1
m = json.loads((run / "manifest.json").read_text())
side, dt, l0 = m["box_side"], m["params"]["dt"], m["params"]["l0"]
periodic = m["box_kind"] == "periodic"

frames = pl.read_parquet(run / "frames" / "*.parquet").sort("step", "cell", "bead")
cells = pl.read_parquet(run / "cells" / "*.parquet")
structure = pl.read_parquet(run / "analysis" / "cell_structure" / "*.parquet")
lineage = None
if list((run / "lineage").glob("*.parquet")):
    lineage = {r["cell"]: r for r in pl.read_parquet(run / "lineage" / "*.parquet").to_dicts()}

steps = frames["step"].unique().sort().to_list()
chosen = steps[::every]


def read(path):
    r = vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    r.Update()
    d = r.GetOutput()
    assert d.GetNumberOfPoints() > 0, path
    return d


def array(data, name):
    a = data.GetArray(name)
    assert a is not None, name
    return vtk_to_numpy(a)


for kind in ("cells", "bonds"):
    sets = ET.parse(out / f"{kind}.pvd").getroot().find("Collection").findall("DataSet")
    files = [s.get("file") for s in sets]
    times = [float(s.get("timestep")) for s in sets]
    assert files == [f"frames/{kind}_{s:010d}.vtp" for s in chosen], (kind, files[:3], chosen[:3])
    assert np.allclose(times, [s * dt for s in chosen], rtol=0, atol=1e-9), times[:3]

paths = {}
previous = {}
for step in steps:
    f = frames.filter(pl.col("step") == step)
    ids = f["cell"].unique().sort().to_list()
    # The centres' paths from the first frame, from every frame (as mobility is defined).
    # Summed bead by bead in ring order, as the engine does, so that the tiny steps of the
    # passive stage compare to the bit and not to the rounding of another summation order.
    now = {}
    for (c,), g in f.group_by("cell"):
        xs, ys = g["x"].to_list(), g["y"].to_list()
        now[c] = (sum(xs) / len(xs), sum(ys) / len(ys))
    paths = {c: paths.get(c, 0.0) + (np.hypot(now[c][0] - previous[c][0],
                                               now[c][1] - previous[c][1]) if c in previous else 0.0)
             for c in now}
    previous = now
    if step not in chosen:
        continue
    poly = read(out / "frames" / f"cells_{step:010d}.vtp")
    bonds = read(out / "frames" / f"bonds_{step:010d}.vtp")
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    assert np.array_equal(pts, vtk_to_numpy(bonds.GetPoints().GetData()))
    cd = poly.GetCellData()
    cell_ids = array(cd, "cell")
    image = array(cd, "image") if images else np.zeros(len(cell_ids), dtype=int)
    originals = cell_ids[image == 0]
    assert sorted(originals.tolist()) == ids, (step, len(originals), len(ids))
    assert poly.GetNumberOfPolys() == len(cell_ids)
    # Each polygon: its cell's beads in order, moved by whole box sides.
    polys = poly.GetPolys()
    offsets = vtk_to_numpy(polys.GetOffsetsArray())
    conn = vtk_to_numpy(polys.GetConnectivityArray())
    by_cell = {c: g for (c,), g in f.group_by("cell")}
    shifts = {}
    for k, c in enumerate(cell_ids):
        g = by_cell[int(c)].sort("bead")
        xy = g.select("x", "y").to_numpy()
        ring = pts[conn[offsets[k]:offsets[k + 1]], :2]
        assert len(ring) == len(xy), (step, c)
        shift = ring - xy
        assert np.allclose(shift, shift[0], atol=1e-9), (step, c)
        n = shift[0] / side
        assert (not periodic and np.allclose(shift[0], 0)) or np.allclose(n, np.round(n), atol=1e-9)
        if image[k] == 0:
            shifts[int(c)] = shift[0]
            if periodic:
                cx, cy = ring.mean(axis=0)
                assert 0 <= cx < side and 0 <= cy < side, (step, c, cx, cy)
        else:
            assert not np.allclose(shift[0], shifts[int(c)]), (step, c)
            assert ring[:, 0].min() < side and ring[:, 0].max() > 0
            assert ring[:, 1].min() < side and ring[:, 1].max() > 0
    # Per-cell fields against the tables, by cell id.
    want = cells.filter(pl.col("step") == step).sort("cell")
    got = pl.DataFrame({"cell": cell_ids.astype(np.int32),
                        "area_v": array(cd, "area"), "perimeter_v": array(cd, "perimeter"),
                        "shape_index_v": array(cd, "shape_index"),
                        "z_v": array(cd, "coordination"), "mobility_v": array(cd, "mobility")})
    j = got.join(want, on="cell", how="left")
    assert j["area"].null_count() == 0, step
    for col in ("area", "perimeter", "shape_index"):
        assert np.allclose(j[f"{col}_v"], j[col], rtol=1e-12, atol=1e-12), (step, col)
    s = got.join(structure.filter(pl.col("step") == step), on="cell", how="left")
    assert s["z"].null_count() == 0, step
    assert (s["z_v"] == s["z"]).all(), (step, "z")
    total = sum(paths[c] for c in ids)
    mob = np.array([paths[int(c)] / total if total > 0 else 0.0 for c in cell_ids])
    assert np.allclose(got["mobility_v"], mob, rtol=1e-9, atol=1e-15), (step, "mobility")
    if lineage is not None:
        parent = array(cd, "parent")
        generation = array(cd, "generation")
        for c, p, gen in zip(cell_ids, parent, generation):
            row = lineage.get(int(c))
            if row is None:
                assert p == -1 and gen == -1
            else:
                assert p == (-1 if row["parent"] is None else row["parent"]), (step, c)
                assert gen == row["generation"], (step, c)
    # Bonds: one line per bead, bead k to k + 1 of its ring, tension |l - l0|; and the cells'
    # mean tension is the table's.
    bd = bonds.GetCellData()
    lines = bonds.GetLines()
    lo = vtk_to_numpy(lines.GetOffsetsArray())
    lc = vtk_to_numpy(lines.GetConnectivityArray())
    assert bonds.GetNumberOfLines() == len(conn)
    a, b = lc[lo[:-1]], lc[lo[:-1] + 1]
    length = np.hypot(*(pts[b, :2] - pts[a, :2]).T)
    assert np.allclose(array(bd, "length"), length, rtol=1e-12)
    tension = array(bd, "tension")
    assert np.allclose(tension, np.abs(length - l0), rtol=1e-12, atol=1e-15)
    bond_cell = array(bd, "cell")
    bond_image = array(bd, "image") if images else np.zeros(len(bond_cell), dtype=int)
    mean = pl.DataFrame({"cell": bond_cell, "t": tension, "i": bond_image}).filter(
        pl.col("i") == 0).group_by("cell").agg(pl.col("t").mean())
    s = mean.join(structure.filter(pl.col("step") == step), on="cell")
    assert len(s) == len(ids)
    assert np.allclose(s["t"], s["tension"], rtol=1e-9), (step, "tension")

print(f"ok {len(chosen)} frames")
