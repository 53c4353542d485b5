"""Engine errors reach Python as the documented classes, with the engine's message."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import tissue_ecs as te
from conftest import table


def test_a_missing_run_directory(tmp_path):
    with pytest.raises(te.RunError, match="not a run directory"):
        te.open_run(tmp_path / "nothing")
    with pytest.raises(te.RunError, match="not a run directory"):
        te.Simulation.resume(tmp_path / "nothing")
    with pytest.raises(te.RunError):
        te.analyze(tmp_path / "nothing")


def test_an_existing_run_is_refused_and_a_live_one_is_locked(tmp_path, small):
    s = te.Scene.from_ron(small)
    first = te.Simulation(s, out=tmp_path / "r")
    with pytest.raises(te.LockError) as e:
        te.Simulation(s, out=tmp_path / "r", overwrite=True)
    assert "lock" in str(e.value).lower()
    first.run(progress=False)
    first.close()
    with pytest.raises(te.RunError, match="already holds a run"):
        te.Simulation(s, out=tmp_path / "r")
    te.Simulation(s, out=tmp_path / "r", overwrite=True).close()
    assert issubclass(te.LockError, te.TissueError) and issubclass(te.SceneError, te.TissueError)


def test_a_run_that_blows_up_raises_run_error_and_keeps_what_it_wrote(tmp_path, small):
    s = te.Scene.from_ron(small.replace("stages:", "safety: (max_step: 0.004), stages:"))
    sim = te.Simulation(s, out=tmp_path / "r")
    with pytest.raises(te.RunError) as e:
        sim.run(progress=False)
    assert "step" in str(e.value) and e.value.report["status"] == "failed"
    assert te.open_run(tmp_path / "r").status == "failed"
    assert table(tmp_path / "r", "frames").height > 0


INTERRUPTED = """
import sys, tissue_ecs as te
s = te.Scene.from_ron(sys.argv[2])
s.set("stages[1].steps", 10_000_000)
sim = te.Simulation(s, out=sys.argv[1])
def progress(step, total, stage):
    print("running", step, flush=True)
try:
    sim.run(progress=progress)
except KeyboardInterrupt:
    print("interrupted at", sim.step, flush=True)
    sys.exit(130)
"""


def test_ctrl_c_stops_the_run_cleanly_with_a_checkpoint_and_resume_continues(tmp_path, small):
    p = subprocess.Popen([sys.executable, "-c", INTERRUPTED, str(tmp_path / "r"), small],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert line.startswith("running"), line + p.stderr.read()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, out + err
    step = int(out.split("interrupted at")[1])
    run = te.open_run(tmp_path / "r")
    assert run.status == "interrupted"
    ckpts = sorted((tmp_path / "r" / "checkpoints").glob("ckpt-*.bin"))
    assert ckpts and int(ckpts[-1].stem.split("-")[1]) == step
    sim = te.Simulation.resume(tmp_path / "r", threads=1)
    assert sim.step == step
    sim.run(steps=500, progress=False)
    assert sim.step == step + 500


STOPPED_AND_RESUMED = """
import sys, tissue_ecs as te
from pathlib import Path
out, ron = Path(sys.argv[1]), sys.argv[2]
if (out / "manifest.json").is_file():
    sim = te.Simulation.resume(out, threads=1)
else:
    sim = te.Simulation(te.Scene.from_ron(ron), out=out, threads=1)
def progress(step, total, stage):
    print("running", step, flush=True)
try:
    sim.run(progress=progress)
except KeyboardInterrupt:
    sys.exit(130)
"""


def test_a_run_stopped_three_times_and_resumed_ends_with_the_analysis_of_one_that_never_stopped(
        tmp_path, small):
    ron = (small.replace("Active(steps: 700)", "Active(steps: 3000000)")
           .replace("analysis: ()", "analysis: (from: 0)")
           .replace("frames: (trigger: Periodic(period: 50))",
                    "frames: (trigger: Periodic(period: 10000))")
           .replace("checkpoint: Periodic(period: 200)", "checkpoint: Periodic(period: 100000)"))
    reference = te.Simulation(te.Scene.from_ron(ron), out=tmp_path / "reference", threads=1)
    assert reference.run(progress=False)["status"] == "completed"
    run = tmp_path / "r"
    stops = 0
    # Ctrl-C, SIGKILL, Ctrl-C, each a moment after the run (or its resume) is under way.
    for k, signal_to_send in enumerate((signal.SIGINT, signal.SIGKILL, signal.SIGINT, None)):
        p = subprocess.Popen([sys.executable, "-c", STOPPED_AND_RESUMED, str(run), ron],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = p.stdout.readline()
        if signal_to_send is not None and line.startswith("running"):
            time.sleep(0.2 + 0.1 * k)
            p.send_signal(signal_to_send)
        out, err = p.communicate(timeout=300)
        if p.returncode in (130, -signal.SIGKILL):
            stops += 1
        else:
            assert p.returncode == 0, line + out + err
            break
    assert stops == 3, "the run finished before it was stopped three times"
    assert te.open_run(run).status == "completed"
    assert len(te.open_run(run).manifest["resumed_from_steps"]) == 3
    names = sorted(d.name for d in (tmp_path / "reference" / "analysis").iterdir())
    assert {"diffusivity", "msd", "cell_structure"} <= set(names)
    for name in names:
        assert table(run, f"analysis/{name}").equals(
            table(tmp_path / "reference", f"analysis/{name}")), name
