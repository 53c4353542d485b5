"""tissue_ecs: run tissue-ecs scenes from Python and read their results as polars frames.

    import tissue_ecs as te
    scene = te.Scene.load("quickstart")
    scene.set("params.k_adh_tilde", 0.25)
    sim = te.Simulation(scene, out="runs/solid", threads=2)
    sim.run()                      # progress bar in a terminal or a notebook
    msd = sim.run_dir().analysis("msd").collect()

The engine is the library crate itself (`tissue_ecs._native`), stepping with the GIL released;
the tables are the run directory's Parquet files, read by polars (docs/output.md has their
schemas, docs/python.md this package).
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Callable, Iterable, Optional, Union

import numpy as np
import polars as pl

from . import _native, _probe
from ._probe import ProbeState
from .errors import LockError, OutputError, RunError, SceneError, TissueError

__all__ = [
    "Scene", "Simulation", "ProbeState", "Run", "open_run", "analyze", "render", "Image",
    "sweep", "Sweep", "boundary", "Boundary", "shipped_scenes",
    "TissueError", "SceneError", "RunError", "OutputError", "LockError",
]

PathLike = Union[str, "os.PathLike[str]"]

Scene = _native.Scene
Scene.__doc__ = """A scene: the box, cells, parameters, stages and output of a run.

- `Scene.load(name)`: a shipped scene by name (`"quickstart"`; `tissue_ecs.shipped_scenes()`
  lists them), or a file of that name if one exists.
- `Scene.from_file(path)`, `Scene.from_ron(text, name="scene.ron")`.
- `scene.set(path, value)`: edits a field as `--set` does (`"params.k_adh_tilde"`,
  `"stages[1].steps"`); numbers, booleans and lists are converted, a str is RON text. The
  edited scene is validated at once: a bad path or value raises `SceneError`.
- `scene.check()`: the report of `tissue-ecs check` (raises `SceneError` if unstable);
  `scene.warnings()`: its warnings.
- `scene.text`, `scene.file`, `scene.sets`, `scene.steps`, `scene.is_sweep`.
"""


def shipped_scenes() -> list[str]:
    """The names of the scenes built into the engine."""
    return list(_native.shipped_scenes())


def _parts(dir_: Path) -> list[str]:
    return sorted(str(p) for p in dir_.glob("part-*.parquet"))


class Run:
    """A run directory, finished, killed, interrupted or written by a Slurm task: its manifest
    and lazy polars scans of every table (`frames`, `cells`, `observables`, and the tables under
    `analysis/`). Tables that have no rows yet scan as empty frames with their schema where the
    run wrote one."""

    def __init__(self, dir: PathLike):
        self.dir = Path(dir)
        if not (self.dir / "manifest.json").is_file():
            raise RunError(f"{self.dir}: not a run directory (no manifest.json)")

    @property
    def manifest(self) -> dict:
        """manifest.json as a dict (status, parameters, stages, scene text, timings)."""
        return json.loads((self.dir / "manifest.json").read_text())

    @property
    def status(self) -> str:
        """`running` (or killed), `interrupted`, `completed` or `failed`."""
        return _native.run_status(str(self.dir))

    def tables(self) -> list[str]:
        """The names of the tables present: `frames`, `cells`, ..., `analysis/msd`, ..."""
        names = []
        for d in sorted(self.dir.iterdir()):
            if d.is_dir() and _parts(d):
                names.append(d.name)
        a = self.dir / "analysis"
        if a.is_dir():
            names += [f"analysis/{d.name}" for d in sorted(a.iterdir()) if d.is_dir() and _parts(d)]
        return names

    def scan(self, table: str) -> pl.LazyFrame:
        """A lazy scan of one table (`"frames"`, `"analysis/msd"`)."""
        parts = _parts(self.dir / table)
        if not parts:
            raise OutputError(f"{self.dir / table}: no such table (present: "
                              f"{', '.join(self.tables()) or 'none'})")
        return pl.scan_parquet(parts)

    def frames(self) -> pl.LazyFrame:
        """Bead positions per frame (docs/output.md, `frames`)."""
        return self.scan("frames")

    def cells(self) -> pl.LazyFrame:
        """Per-cell rows per sample: centre, area, perimeter, shape index, polarity."""
        return self.scan("cells")

    def observables(self) -> pl.LazyFrame:
        """The tissue's time series (area fraction, shape index, tension, ...)."""
        return self.scan("observables")

    def lineage(self) -> pl.LazyFrame:
        """Every cell's life in a tissue that changes (scene `growth`, or a system's edits): its
        parent, generation, birth and end step and how it ended (docs/output.md, `lineage`)."""
        return self.scan("lineage")

    def analysis(self, name: str) -> pl.LazyFrame:
        """One table of `analysis/` (`"msd"`, `"diffusivity"`, `"tissue"`, ...)."""
        return self.scan(f"analysis/{name}")

    def export_vtk(self, out: PathLike, start: Optional[int] = None, to: Optional[int] = None,
                   every: int = 1, images: bool = False) -> Path:
        """`tissue-ecs export RUN --vtk OUT`: the frames from step `start` to `to`, every
        `every`-th, as VTK XML PolyData for ParaView and OVITO (`OUT/cells.pvd`, `OUT/bonds.pvd`
        and `OUT/frames/*.vtp`; `images` adds the periodic copies of cells crossing the box's
        edge). `OUT` must not exist; it appears complete or not at all. Returns `OUT`."""
        frames, first, last, unfinished = _native.export_vtk(str(self.dir), str(out), start, to,
                                                             every, images)
        if unfinished is not None:
            warnings.warn(f"{self.dir} is not completed (status {unfinished}); its frames are "
                          f"exported as far as they were written")
        return Path(out)

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r}, status={self.status!r})"


def open_run(dir: PathLike) -> Run:
    """Opens a run directory for reading (no lock is taken; a running run can be read)."""
    return Run(dir)


def _tqdm(total: int, initial: int):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="step", unit_scale=True, dynamic_ncols=True,
                desc="tissue-ecs")


class Simulation:
    """One run of a scene, stepped from Python.

    `Simulation(scene, out="runs/x", threads=2)` opens the run directory `out` (default
    `runs/<scene name>`; `out=None` is that default, pass `write=False` to write nothing) as
    `tissue-ecs scene` does: an existing run there is refused unless `overwrite=True`, and the
    directory is locked while the object lives (`close()` or a `with` block ends it).
    `Simulation.resume(dir)` reopens a killed or interrupted run at its newest checkpoint.
    Results are the same as the command line's for the same scene and seed, whatever `threads`.
    """

    def __init__(self, scene: Scene, out: Optional[PathLike] = None, threads: Optional[int] = None,
                 overwrite: bool = False, write: bool = True, break_lock: bool = False,
                 _native_sim=None):
        if _native_sim is not None:
            self._sim = _native_sim
            return
        if not isinstance(scene, Scene):
            raise TypeError(f"scene must be a tissue_ecs.Scene, not {type(scene).__name__}")
        if write and out is None:
            out = Path("runs") / Path(scene.file).stem
        self._sim = _native.Simulation(scene, None if not write else str(out), threads,
                                       overwrite, break_lock)

    @classmethod
    def resume(cls, dir: PathLike, threads: Optional[int] = None,
               break_lock: bool = False) -> "Simulation":
        """Reopens the run in `dir` at its newest intact checkpoint; `run()` continues it, and
        its rows are those of a run that never stopped."""
        return cls(None, _native_sim=_native.Simulation.resume(str(dir), threads, break_lock))

    def run(self, steps: Optional[int] = None,
            progress: Union[bool, Callable[[int, int, str], None], None] = True) -> Optional[dict]:
        """Steps `steps` more steps, or to the end of the scene's stages (`None`).

        Shows a progress bar (tqdm.auto: a terminal bar or a notebook widget) unless
        `progress=False`; a callable gets `(step, total, stage_name)` instead. The GIL is
        released while it steps. Returns the run's report (a dict: status, steps, wall_seconds,
        bead_steps_per_second, timing, analysis) once the run has ended, else None.

        Ctrl-C (a KeyboardInterrupt, or a notebook's interrupt) stops the run at the end of the
        step with a checkpoint and status `interrupted`, as SIGINT does to the binary, and is
        raised again; `Simulation.resume(dir)` continues it. A fault (a bead moving too far,
        a non-finite position, an overlap) raises `RunError`; everything written before stays
        readable.
        """
        bar, cb = None, None
        if callable(progress):
            cb = progress
        elif progress:
            bar = _tqdm(self._sim.total_steps, self._sim.step)

            def cb(step, total, stage):
                bar.set_postfix_str(stage, refresh=False)
                bar.update(step - bar.n)
        try:
            return self._sim.run(steps, cb)
        finally:
            if bar is not None:
                bar.update(self._sim.step - bar.n)
                bar.close()

    def add_probe(self, fn: Callable[[ProbeState], object], every: int = 5000,
                  name: Optional[str] = None) -> None:
        """Calls `fn(state)` every `every` steps (from step 0; `state` is a `ProbeState` with
        zero-copy numpy views of the bead coordinates and the polarity) and writes the rows it
        returns (a dict of columns or scalars, a polars or pandas DataFrame, or None) to the
        run's table `analysis/<name>` (default: the function's name when it is a valid table
        name, else `probe`, `probe_2`, ... unused by this simulation's other probes), with
        `step`, `stage` and `time` added. The table checkpoints and resumes like the engine's own; after
        `Simulation.resume`, add the probe again. A probe that raises, or returns rows that do
        not fit its table, stops the run with `RunError` carrying the Python traceback; every
        row written before stays readable."""
        used = self.__dict__.setdefault("_probe_names", set())
        if name is None:
            name = getattr(fn, "__name__", "")
            if not (name.isascii() and name.replace("_", "a").isalnum()) or name in used:
                # A lambda's "<lambda>" is no table name: the first free probe, probe_2, ...
                name, k = "probe", 1
                while name in used:
                    k += 1
                    name = f"probe_{k}"
        counts = self._sim.beads_per_cell()
        shape = (len(counts), counts[0]) if counts and len(set(counts)) == 1 else (-1,)
        self._sim.add_probe(name, int(every),
                            lambda *a, _fn=fn, _shape=shape: _probe.invoke(_fn, _shape, *a))
        used.add(name)

    @property
    def probe_seconds(self) -> float:
        """Wall seconds spent so far in this simulation's probes (the calls, their views and the
        writing of their rows), to set a probe's cost against the run's."""
        return self._sim.probe_seconds

    @property
    def step(self) -> int:
        """Global step (0 before the first)."""
        return self._sim.step

    @property
    def time(self) -> float:
        """Time since the start of the current stage."""
        return self._sim.time

    @property
    def stage(self) -> int:
        """Index of the current stage."""
        return self._sim.stage

    @property
    def total_steps(self) -> int:
        """Steps of all the scene's stages."""
        return self._sim.total_steps

    @property
    def out(self) -> Optional[Path]:
        """The run directory (None when nothing is written)."""
        o = self._sim.out
        return None if o is None else Path(o)

    @property
    def report(self) -> Optional[dict]:
        """The final report once the run has ended."""
        return self._sim.report

    def positions(self, flat: bool = False) -> np.ndarray:
        """Bead positions (unwrapped, float64), cells x beads x 2, a copy; `flat=True` gives
        beads x 2 in cell order, which also serves tissues whose cells differ in bead count."""
        xy = np.frombuffer(self._sim._positions_bytes(), dtype="<f8").reshape(-1, 2)
        if flat:
            return xy
        counts = self._sim.beads_per_cell()
        if len(set(counts)) > 1:
            raise ValueError("the cells have different bead counts; use positions(flat=True)")
        return xy.reshape(len(counts), counts[0] if counts else 0, 2)

    def polarity(self) -> np.ndarray:
        """Polarity angles theta of the cells (float64, in cell order), a copy."""
        return np.frombuffer(self._sim._polarity_bytes(), dtype="<f8")

    def run_dir(self) -> Run:
        """The run directory for reading (`Run`)."""
        if self.out is None:
            raise RunError("this simulation writes no run directory (write=False)")
        return Run(self.out)

    def frames(self) -> pl.DataFrame:
        """Every `frames` row written so far (bead positions per frame)."""
        return self.run_dir().frames().collect()

    def cells(self) -> pl.DataFrame:
        """Every `cells` row written so far."""
        return self.run_dir().cells().collect()

    def observables(self) -> pl.DataFrame:
        """Every `observables` row written so far."""
        return self.run_dir().observables().collect()

    def close(self) -> None:
        """Releases the run directory's lock; the simulation cannot be used after."""
        self._sim.close()

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Simulation(step={self.step}/{self.total_steps}, out={str(self.out)!r})"


def analyze(dir: PathLike, out: Optional[PathLike] = None, start: Optional[int] = None,
            end: Optional[int] = None, probes: Optional[Iterable[str]] = None,
            fluid_threshold: Optional[float] = None, phase_rule: Optional[str] = None,
            displacement_lag: Optional[int] = None) -> dict[str, pl.DataFrame]:
    """`tissue-ecs analyze` on a finished or killed run: writes every analysis table (to
    `out`, default `DIR/analysis`, replaced) and returns them as polars DataFrames by name.
    `start`/`end` bound the steps used (`--from`/`--to`), `probes` picks analyses (`"msd"`,
    `"contacts"`, ...), `phase_rule` is `"paper"`, `"ratio"` or `"slope"`. A setting left None
    is the one of the scene's `analysis` section, so the run is analysed as it was in-run
    (else t0 1e5 steps into the last active stage, threshold 0.001, the paper's rule)."""
    _native.analyze(str(dir), None if out is None else str(out), start, end,
                    None if probes is None else list(probes), fluid_threshold, phase_rule,
                    displacement_lag)
    root = Path(out) if out is not None else Path(dir) / "analysis"
    return {d.name: pl.read_parquet(_parts(d)) for d in sorted(root.iterdir())
            if d.is_dir() and _parts(d)}


class Image:
    """A rendered PNG: `path`, `step` (the frame drawn) and `data` (the bytes); Jupyter shows it
    inline."""

    def __init__(self, path: Path, step: int):
        self.path, self.step = Path(path), step

    @property
    def data(self) -> bytes:
        return self.path.read_bytes()

    def _repr_png_(self) -> bytes:
        return self.data

    def __repr__(self) -> str:
        return f"Image({str(self.path)!r}, step={self.step})"


def render(dir: PathLike, out: Optional[PathLike] = None, step: Optional[int] = None,
           color: str = "shape", size: int = 900, trajectories: bool = False,
           arrows: bool = False, start: Optional[int] = None, rosettes: bool = False) -> Image:
    """`tissue-ecs render`: draws a frame of a run (default the last) as a PNG, coloured by
    `"shape"`, `"tension"`, `"mobility"`, `"z"` or `"none"`; `trajectories`/`arrows` add the
    centres' paths or displacements from `start`, `rosettes` marks junctions of five or more
    cells. Writes `out` (default `DIR/render-...png`, as the CLI) and returns an `Image`, which a
    notebook shows."""
    path, drawn = _native.render(str(dir), None if out is None else str(out), step, color, size,
                                 trajectories, arrows, start, rosettes)
    return Image(Path(path), drawn)


def _ron(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    raise TypeError(f"a swept value must be a number, not {type(v).__name__}")


def _sweep_text(grid, points, repeats) -> str:
    parts = []
    if grid is not None:
        cells = ", ".join(f'("{k}", [{", ".join(_ron(x) for x in v)}])' for k, v in grid.items())
        parts.append(f"grid: [{cells}]")
    if points is not None:
        rows = ", ".join("[" + ", ".join(f'("{k}", {_ron(x)})' for k, x in p.items()) + "]"
                         for p in points)
        parts.append(f"points: [{rows}]")
    parts.append(f"repeats: {int(repeats)}")
    return "(" + ", ".join(parts) + ")"


class Sweep:
    """A sweep's results: `points` (one row per point: ensemble D_eff by each estimator, beta,
    phase, observables with standard errors over repeats), `summary` (one row per run),
    `outcomes` (what each run of this call did), `dir`. For a Slurm sweep, `scripts` holds the
    job array's and the summary job's script paths and the tables are empty until they ran."""

    def __init__(self, dir, outcomes, scripts=None):
        self.dir, self.outcomes, self.scripts = Path(dir), outcomes, scripts

    def _table(self, name) -> pl.DataFrame:
        parts = _parts(self.dir / name)
        return pl.read_parquet(parts) if parts else pl.DataFrame()

    @property
    def points(self) -> pl.DataFrame:
        return self._table("points")

    @property
    def summary(self) -> pl.DataFrame:
        return self._table("summary")

    def run(self, index: int) -> Run:
        """Run `index` of the sweep (a row of `summary`)."""
        return Run(self.dir / self.summary.filter(pl.col("run") == index)["dir"][0])

    def __repr__(self) -> str:
        return f"Sweep({str(self.dir)!r}, {len(self.outcomes)} run(s) this call)"


class Boundary:
    """A boundary search's directory: `runs` (one row per run), `rounds` (one per round: the
    estimate and interval it started from, the runs it chose and why) and `crossings` (one per
    crossing: status, estimate, interval, runs, CPU-hours), as polars DataFrames
    (docs/output.md, "Boundary searches"), and `news`, the lines the search printed."""

    def __init__(self, out: PathLike, news: list):
        self.dir = Path(out)
        self.news = list(news)

    def _table(self, name: str) -> pl.DataFrame:
        files = sorted((self.dir / "boundary" / name).glob("*.parquet"))
        return pl.concat([pl.read_parquet(f) for f in files], how="diagonal_relaxed") \
            if files else pl.DataFrame()

    @property
    def runs(self) -> pl.DataFrame:
        return self._table("runs")

    @property
    def rounds(self) -> pl.DataFrame:
        return self._table("rounds")

    @property
    def crossings(self) -> pl.DataFrame:
        return self._table("crossings")

    def __repr__(self) -> str:
        return f"Boundary({str(self.dir)!r})"


def boundary(scene: Scene, out: Optional[PathLike] = None, threads: Optional[int] = None,
             seed_from: Optional[list] = None, **settings) -> Boundary:
    """Runs (or continues) a boundary search: `scene`'s `boundary` section, with any of its
    fields given as keywords (`axis="params.k_adh_tilde"`, `bracket=(0.01, 0.1)`,
    `target="Relative(0.1)"`, `max_runs=30`, ...; a scene without the section needs `axis` and
    `bracket`), into `out` (default `runs/<scene name>`) on `threads` threads (default all
    cores). Stopped (Ctrl-C raises KeyboardInterrupt) and called again, it goes on where it was.
    `seed_from` (directories) takes completed runs of the same scene into the search before its
    first round, one per seed, as `--seed-from` does. Returns a `Boundary` with the `runs`, `rounds` and `crossings` tables (docs/scenes.md,
    "Boundary searches")."""
    items = {}
    for key, value in settings.items():
        # Paths are RON strings, pairs RON tuples, names and variants RON text as given.
        if key == "axis":
            value = json.dumps(str(value))
        elif key == "bracket":
            lo, hi = value
            value = f"({_ron(float(lo))}, {_ron(float(hi))})"
        elif key == "line":
            path, values = value
            value = f"({json.dumps(str(path))}, [{', '.join(_ron(float(v)) for v in values)}])"
        elif isinstance(value, (bool, int, float)):
            value = _ron(value)
        items[key] = str(value)
    s = Scene.from_ron(scene.text, scene.file)
    try:
        for key, value in items.items():
            s.set(f"boundary.{key}", value)
    except SceneError:
        # A scene without the section takes it whole (a field alone would leave it invalid).
        if not {"axis", "bracket"} <= items.keys():
            raise
        s = Scene.from_ron(scene.text, scene.file)
        s.set("boundary", "(" + ", ".join(f"{k}: {v}" for k, v in items.items()) + ")")
    out = Path(out) if out is not None else Path("runs") / Path(s.file).stem
    status, news = _native.boundary_run(s, str(out), threads or os.cpu_count() or 1,
                                        [str(d) for d in (seed_from or [])])
    if status == "interrupted":
        raise KeyboardInterrupt("boundary search interrupted: call again to go on")
    return Boundary(out, news)


def sweep(scene: Scene, grid: Optional[dict] = None, points: Optional[list] = None,
          repeats: Optional[int] = None, out: Optional[PathLike] = None,
          threads: Optional[int] = None, overwrite: bool = False, progress: bool = True,
          slurm: bool = False, binary: Optional[PathLike] = None, time: str = "04:00:00",
          cpus_per_task: int = 1, partition: Optional[str] = None,
          max_parallel: Optional[int] = None) -> Sweep:
    """Runs a sweep: `scene`'s own `sweep` section, or `grid` (`{"params.k_adh_tilde": [...]}`,
    the Cartesian product) or `points` (a list of `{path: value}`) times `repeats`, into `out`
    (default `runs/<scene name>`), in the hive layout of `tissue-ecs scene` with the same seeds.

    Runs go several at once on `threads` threads (default all cores, one thread per run while
    there are more runs than threads); completed runs are skipped, interrupted or killed ones
    resumed, unless `overwrite`. Ctrl-C stops every run with a checkpoint and raises
    KeyboardInterrupt; calling again finishes them. Returns a `Sweep` with the `points` and
    `summary` tables.

    With `slurm=True` nothing runs here: the job array of `tissue-ecs slurm` is written into
    `OUT/slurm/` for the `tissue-ecs` `binary` on the cluster (default: the one on PATH), with
    `time`, `cpus_per_task`, `partition` and `max_parallel` as sbatch takes them; submit the
    scripts with sbatch (`Sweep.scripts`).
    """
    import shutil

    s = Scene.from_ron(scene.text, scene.file)
    if grid is not None or points is not None or repeats is not None:
        if grid is not None and points is not None:
            raise ValueError("give grid or points, not both")
        if grid is None and points is None:
            raise ValueError("repeats needs grid or points")
        s.set("sweep", _sweep_text(grid, points, 1 if repeats is None else repeats))
    if not s.is_sweep:
        raise SceneError(f"{scene.file}: not a sweep: give grid= or points=, or a scene with a "
                         "`sweep` section")
    out = Path(out) if out is not None else Path("runs") / Path(s.file).stem
    plan = _native.sweep_plan(s)
    if slurm:
        binary = binary or shutil.which("tissue-ecs")
        if binary is None:
            raise RunError("no tissue-ecs binary on PATH for the Slurm tasks: give binary= "
                           "(`cargo install --path .` puts it on PATH)")
        scripts = _native.sweep_slurm(s, str(out), str(binary), time, cpus_per_task, partition,
                                      max_parallel, None)
        return Sweep(out, [], scripts)
    todo = [r for r in plan
            if overwrite or _native.run_status(str(out / r["dir"])) != "completed"]
    bar = _tqdm(len(todo), 0) if progress and todo else None
    try:
        outcomes = _native.sweep_run(s, str(out), [r["index"] for r in todo],
                                     threads or os.cpu_count() or 1, overwrite,
                                     None if bar is None else lambda k, o: bar.update(1))
    finally:
        if bar is not None:
            bar.close()
    outcomes = {k: (status, message) for k, status, message in outcomes}
    _native.sweep_summarize(s, str(out))
    return Sweep(out, [{"index": r["index"], "label": r["label"],
                        "outcome": outcomes.get(r["index"], ("not run", ""))[0],
                        "message": outcomes.get(r["index"], ("not run", ""))[1]} for r in todo])
