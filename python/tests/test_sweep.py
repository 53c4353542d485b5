"""Sweeps from Python: the same runs and tables as `tissue-ecs scene` on a sweep scene."""
import subprocess

import polars as pl
import pytest

import tissue_ecs as te
from conftest import table


def test_a_python_sweep_gives_the_binarys_runs_and_points(tmp_path, small, binary):
    grid = {"params.k_adh_tilde": [8.3e-5, 0.25]}
    sw = te.sweep(te.Scene.from_ron(small, "small.ron"), grid=grid, repeats=2,
                  out=tmp_path / "py", threads=2, progress=False)
    assert [o["outcome"] for o in sw.outcomes] == ["completed"] * 4
    pts = sw.points
    assert pts.height == 2 and (pts["repeats"] == 2).all() and "d_eff_paper" in pts.columns
    assert sw.summary.height == 4 and sw.run(3).status == "completed"
    # The same sweep through the binary: identical run tables and points.
    f = tmp_path / "small.ron"
    f.write_text(small)
    cli = subprocess.run([binary, "scene", str(f), "--out", str(tmp_path / "cli"), "--threads", "2",
                          "--set", 'sweep=(grid: [("params.k_adh_tilde", [8.3e-05, 0.25])], repeats: 2)'],
                         capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    for run in sw.summary["dir"]:
        for name in ["frames", "analysis/msd"]:
            assert table(tmp_path / "py" / run, name).equals(table(tmp_path / "cli" / run, name))
    drop = ["dir"]
    assert table(tmp_path / "py", "points").drop(drop).equals(
        table(tmp_path / "cli", "points").drop(drop))
    # Again: every run is complete, nothing runs.
    again = te.sweep(te.Scene.from_ron(small, "small.ron"), grid=grid, repeats=2,
                     out=tmp_path / "py", progress=False)
    assert again.outcomes == [] and again.points.equals(pts)


def test_a_sweep_written_for_slurm(tmp_path, small, binary):
    sw = te.sweep(te.Scene.from_ron(small, "small.ron"), points=[{"params.k_adh": 0.0},
                                                                 {"params.k_adh": 30.0}],
                  out=tmp_path / "s", slurm=True, binary=binary, time="00:10:00")
    array, summary = sw.scripts
    text = open(array).read()
    assert "--array=0-1" in text and "--point" in text and binary in text
    assert (tmp_path / "s" / "slurm" / "scene.ron").is_file()
    assert sw.points.height == 0


def test_sweep_arguments_are_checked(small):
    s = te.Scene.from_ron(small)
    with pytest.raises(te.SceneError, match="not a sweep"):
        te.sweep(s)
    with pytest.raises(ValueError):
        te.sweep(s, grid={"params.k_adh": [1.0]}, points=[{"params.k_adh": 1.0}])
    with pytest.raises(te.SceneError):
        te.sweep(s, grid={"params.no_such": [1.0]}, progress=False)
