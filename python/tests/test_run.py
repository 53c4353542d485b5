"""Runs from Python: the same rows as the binary, stepping in pieces, state, readers."""
import json
import subprocess

import numpy as np
import polars as pl
import pytest

import tissue_ecs as te
from conftest import table


def test_a_python_run_writes_the_rows_of_the_binary_bit_for_bit(tmp_path, small, binary):
    f = tmp_path / "small.ron"
    f.write_text(small)
    cli = subprocess.run([binary, "scene", str(f), "--out", str(tmp_path / "cli"),
                          "--threads", "1"], capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    sim = te.Simulation(te.Scene.from_file(f), out=tmp_path / "py", threads=2)
    report = sim.run(progress=False)
    assert report["status"] == "completed" and report["steps"] == 1000
    for name in ["frames", "cells", "observables", "analysis/msd", "analysis/tissue"]:
        a, b = table(tmp_path / "cli", name), table(tmp_path / "py", name)
        assert a.equals(b), name
    m = json.loads((tmp_path / "py" / "manifest.json").read_text())
    assert m["status"] == "completed" and m["threads"] == 2


def test_stepping_in_pieces_gives_the_same_run(tmp_path, small):
    whole = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "whole")
    whole.run(progress=False)
    parts = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "parts")
    seen = []
    while parts.run(steps=137, progress=lambda s, t, n: seen.append(s)) is None:
        assert parts.step % 137 == 0
        # Every row so far is readable between the pieces.
        assert parts.frames()["step"].max() <= parts.step
    assert parts.step == 1000 and parts.report["status"] == "completed"
    for name in ["frames", "cells", "observables", "analysis/diffusivity"]:
        assert table(tmp_path / "whole", name).equals(table(tmp_path / "parts", name)), name
    # After the end, run() returns the same report and steps no more.
    assert parts.run(progress=False)["final_step"] == 1000


def test_state_and_readers(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    assert sim.step == 0 and sim.total_steps == 1000
    p0 = sim.positions()
    assert p0.shape == (9, 16, 2) and p0.dtype == np.float64
    assert sim.positions(flat=True).shape == (144, 2)
    assert sim.polarity().shape == (9,)
    sim.run(steps=400, progress=False)
    assert sim.step == 400 and sim.stage == 1
    assert sim.time == pytest.approx(100 * 0.001)
    p1 = sim.positions()
    # Rings are closed and stay near their centres: no bead is more than a cell away.
    centres = p1.mean(axis=1, keepdims=True)
    assert np.all(np.linalg.norm(p1 - centres, axis=2) < 1.5)
    assert not np.allclose(p0, p1)
    frames = sim.frames()
    assert isinstance(frames, pl.DataFrame) and frames.height > 0
    assert frames["step"].max() == 400
    pd = frames.to_pandas()
    assert len(pd) == frames.height
    sim.run(progress=False)
    run = te.open_run(tmp_path / "r")
    assert run.status == "completed" and "analysis/msd" in run.tables()
    assert isinstance(run.frames(), pl.LazyFrame)
    assert run.analysis("diffusivity").collect()["phase_estimator"][0] == "ratio"
    assert run.observables().collect().height == sim.observables().height
    got = te.analyze(tmp_path / "r", out=tmp_path / "again", probes=["msd", "diffusivity"])
    assert set(got) >= {"msd", "diffusivity"}
    assert got["msd"].equals(run.analysis("msd").collect())


def test_write_false_writes_nothing(tmp_path, small, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = te.Simulation(te.Scene.from_ron(small), write=False)
    assert sim.run(progress=False)["status"] == "completed"
    assert sim.out is None and list(tmp_path.iterdir()) == []
    with pytest.raises(te.RunError):
        sim.frames()


def test_render_draws_a_png_that_a_notebook_shows(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    sim.run(progress=False)
    img = te.render(tmp_path / "r", out=tmp_path / "last.png", color="tension", size=300)
    assert img.step == 1000 and img.path == tmp_path / "last.png"
    assert img._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"
    first = te.render(tmp_path / "r", step=0, size=200)
    assert first.step == 0 and first.path.is_file()
    with pytest.raises(ValueError):
        te.render(tmp_path / "r", color="rainbow")
    with pytest.raises(te.RunError):
        te.render(tmp_path / "nothing")


def test_a_growing_tissue_reads_with_its_lineage_and_positions_flat(tmp_path):
    ron = """Scene(seed: 4, box: Periodic(side: 10.0),
        cells: Random(count: 3, beads: 16, radius: 0.5),
        stages: [Active(steps: 3000)],
        growth: (rate: 0.7, check_every: 20),
        output: (frames: (trigger: Periodic(period: 500))))"""
    sim = te.Simulation(te.Scene.from_ron(ron), out=tmp_path / "grow")
    assert sim.run(progress=False)["status"] == "completed"
    lineage = te.open_run(tmp_path / "grow").lineage().collect()
    divided = lineage.filter(pl.col("end") == "divided").height
    assert divided >= 3 and lineage.height == 3 + 2 * divided
    alive = lineage.filter(pl.col("end") == "alive")["cell"].sort().to_list()
    last = sim.cells().filter(pl.col("step") == 3000)["cell"].sort().to_list()
    assert alive == last
    # Daughters' rings differ in bead count, so positions come flat.
    with pytest.raises(ValueError, match="flat=True"):
        sim.positions()
    assert sim.positions(flat=True).shape[1] == 2


def test_a_run_exports_for_paraview_and_vtk_reads_it(tmp_path, small):
    sim = te.Simulation(te.Scene.from_ron(small), out=tmp_path / "r")
    sim.run(progress=False)
    run = te.open_run(tmp_path / "r")
    out = run.export_vtk(tmp_path / "vtk", every=2)
    frames = run.frames().select("step").unique().sort("step").collect()["step"].to_list()[::2]
    names = sorted(p.name for p in (out / "frames").glob("cells_*.vtp"))
    assert names == [f"cells_{s:010d}.vtp" for s in frames]
    reader = pytest.importorskip("vtkmodules.vtkIOXML").vtkXMLPolyDataReader()
    reader.SetFileName(str(out / "frames" / names[-1]))
    reader.Update()
    last = run.cells().filter(pl.col("step") == frames[-1]).collect()
    assert reader.GetOutput().GetNumberOfPolys() == last.height
    with pytest.raises(te.RunError, match="already exists"):
        run.export_vtk(tmp_path / "vtk")
