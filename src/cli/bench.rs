//! `tissue-ecs bench`: times the step of a relaxed tissue (segments, alternated comparisons of
//! two settings, tissue sizes or thread counts in one process) and prints bead-steps per second
//! with the memory and the host's steal. The method and the current figures are in
//! `docs/performance.md`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;

use crate::worker_pool;

#[derive(Args)]
pub struct BenchArgs {
    /// Cells (the box grows with sqrt(cells) to keep the paper's density, side 46 at 256).
    #[arg(long, default_value_t = 256)]
    cells: u32,
    /// Beads per cell.
    #[arg(long, default_value_t = 50)]
    beads: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Passive relaxation steps before timing.
    #[arg(long, default_value_t = 5000)]
    relax: u64,
    /// Timed active steps (frames every 5000 steps are written, as in the paper's runs).
    #[arg(long, default_value_t = 10000)]
    steps: u64,
    /// Adhesion stiffness K_adh.
    #[arg(long, default_value_t = 0.01)]
    k_adh: f64,
    /// Verlet-list skin (the scene field `neighbour.skin`).
    #[arg(long, default_value_t = 0.2)]
    skin: f64,
    /// The timed steps are timed in this many equal segments; the median and the best segment
    /// are printed beside the overall rate (on a shared machine the best segment is the one least
    /// disturbed by other work).
    #[arg(long, default_value_t = 5)]
    segments: u64,
    /// The published FORTRAN code's bead-steps/s on the paper system, which the rate is printed
    /// as a multiple of. The default is its rate on one core of the machine the performance
    /// targets were set on; `tools/published_code.sh` measures it on this one (it needs the
    /// published source and gfortran).
    #[arg(long, value_name = "BEAD_STEPS_PER_S", default_value_t = FORTRAN_BEAD_STEPS_PER_SECOND)]
    published: f64,
    /// Instead of segments, time the steps in blocks of 200 alternating (A B B A ...) the fused
    /// force-and-move pass (the default) with the separate force and Euler systems, and print
    /// the rate of each and their ratio: both see the same drift of a shared machine, so the
    /// ratio is stable where separate runs are not. The two give the same bits.
    #[arg(long, conflicts_with = "compare_scalar")]
    compare_unfused: bool,
    /// Like --compare-unfused, alternating the vector code (AVX-512 or AVX2, the highest the
    /// processor has: pair kernel, ring kernel, Euler step, list build) with the portable scalar
    /// code. The two give the same bits.
    #[arg(long, conflicts_with = "compare_unfused")]
    compare_scalar: bool,
    /// Also print where the timed steps' time went: each step section's microseconds per step
    /// (the timing table of a scene run), and per worker the fused pass's phases (computing
    /// forces, waiting for the other workers' last groups, moving the beads).
    #[arg(long, conflicts_with_all = ["compare_unfused", "compare_scalar"])]
    phases: bool,
    /// Instead of segments, build a second tissue of this many cells (same density and
    /// parameters), relax both, and alternate blocks of equal bead-steps between them (200 steps
    /// of the larger one and as many bead-steps of the other): prints each one's bead-steps/s and
    /// the ratio of the --cells tissue's rate to this one's. Both see the same drift of a shared
    /// machine, so the ratio measures the scaling where separate runs cannot.
    #[arg(long, value_name = "CELLS", conflicts_with_all = ["compare_unfused", "compare_scalar", "phases"])]
    against: Option<u32>,
    /// Instead of segments, relax the tissue twice, once on --threads workers and once on a
    /// second pool of this many, and alternate 200-step blocks between the two: prints each
    /// one's bead-steps/s, the ratio of the --threads rate to this one's, and whether the two
    /// runs ended with the same bits (they must: results do not depend on the thread count).
    #[arg(long, value_name = "THREADS", conflicts_with_all = ["compare_unfused", "compare_scalar", "phases", "against"])]
    against_threads: Option<usize>,
}

/// Peak resident memory of this process in bytes (Linux `VmHWM`), if known.
fn peak_memory() -> Option<u64> {
    memory_status("VmHWM:")
}

/// Resident memory of this process now in bytes (Linux `VmRSS`), if known.
fn resident_memory() -> Option<u64> {
    memory_status("VmRSS:")
}

/// A field of `/proc/self/status` given in kB, in bytes.
fn memory_status(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The machine's CPU time so far, from the first line of Linux's `/proc/stat`: time stolen by
/// the hypervisor (a virtual machine's vCPUs waiting for a host core) and the total, in clock
/// ticks over all CPUs. `None` where there is no such file.
fn host_cpu_ticks() -> Option<[u64; 2]> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let ticks: Vec<u64> = stat
        .lines()
        .next()?
        .strip_prefix("cpu ")?
        .split_whitespace()
        .map(|v| v.parse().ok())
        .collect::<Option<_>>()?;
    // user nice system idle iowait irq softirq steal (guest time is counted in user already).
    let counted = ticks.get(..8)?;
    Some([counted[7], counted.iter().sum()])
}

/// The share of the machine's CPU time the hypervisor stole between two [`host_cpu_ticks`]
/// readings, as the text the bench lines end with: on a shared virtual machine it says how much
/// of a slow figure is the host's doing. Timed steps shorter than a clock tick (10 ms) may see
/// no tick at all: then the share is not measured.
fn host_steal(before: Option<[u64; 2]>, after: Option<[u64; 2]>) -> String {
    match (before, after) {
        (Some([s0, t0]), Some([s1, t1])) if t1 > t0 => {
            format!(
                "host steal {:.1}% of CPU time",
                100.0 * (s1 - s0) as f64 / (t1 - t0) as f64
            )
        }
        (Some(_), Some(_)) => "host steal unmeasured (no clock tick)".into(),
        _ => "host steal unknown".into(),
    }
}

/// The published FORTRAN code on the paper system, one core of the machine the performance
/// targets were set on (about 165 steps/s); `bench --published` takes another machine's.
const FORTRAN_BEAD_STEPS_PER_SECOND: f64 = 2.1e6;

pub fn bench(a: &BenchArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        a.cells >= 1 && a.beads >= 3,
        "--cells >= 1 and --beads >= 3"
    );
    anyhow::ensure!(
        a.published.is_finite() && a.published > 0.0,
        "--published {}: a rate in bead-steps/s, above zero",
        a.published
    );
    let scene = bench_scene(a, a.cells)?;
    let (pool, threads) = worker_pool(a.threads)?;
    let dir = std::env::temp_dir().join(format!("tissue-ecs-bench-{}", std::process::id()));
    if let Some(other) = a.against {
        return bench_against(a, &scene, other, (&pool, threads), &dir);
    }
    if let Some(other) = a.against_threads {
        return bench_against_threads(a, &scene, (&pool, threads), other, &dir);
    }
    let segments = a.segments.clamp(1, a.steps.max(1));
    let mut ticks = [None; 2];
    let mut before = None;
    let result = pool.install(|| -> Result<(f64, Vec<f64>, usize, u64)> {
        // Only the summary line (not the alternated comparisons) prints the memory.
        if !(a.compare_unfused || a.compare_scalar) {
            before = program_memory(a, &dir)?;
        }
        let mut sim = relaxed_tissue(&scene, &dir, a.relax)?;
        if a.compare_unfused {
            return compare(&mut sim, a.steps, ["fused", "separate"], |sim, first| {
                sim.world
                    .resource_mut::<tissue_ecs::tissue::StepParams>()
                    .fused = first;
            })
            .map(|()| (0.0, Vec::new(), 0, 0));
        }
        if a.compare_scalar {
            anyhow::ensure!(
                tissue_ecs::simd::active(),
                "--compare-scalar: this processor has neither AVX2 nor AVX-512, so only the scalar code runs"
            );
            let compared = compare(&mut sim, a.steps, ["vector", "scalar"], |_, first| {
                tissue_ecs::simd::set_enabled(first);
            });
            tissue_ecs::simd::set_enabled(true);
            return compared.map(|()| (0.0, Vec::new(), 0, 0));
        }
        let builds = || sim_builds(&sim);
        let builds0 = builds();
        let phases = &tissue_ecs::kernels::PASS_PHASES;
        if a.phases {
            sim.world.resource_mut::<tissue_ecs::schedule::SetTimers>().totals = Default::default();
            phases.reset();
            phases.enable(true);
        }
        ticks[0] = host_cpu_ticks();
        let t0 = Instant::now();
        let mut rates = Vec::new();
        for k in 0..segments {
            // Segment k runs steps [k S / n, (k + 1) S / n) of the S timed steps.
            let steps = (k + 1) * a.steps / segments - k * a.steps / segments;
            let t = Instant::now();
            if let Some(f) = sim.advance(steps, true) {
                anyhow::bail!("timed run failed: {f}");
            }
            rates.push(steps as f64 / t.elapsed().as_secs_f64());
        }
        let wall = t0.elapsed().as_secs_f64();
        ticks[1] = host_cpu_ticks();
        if a.phases {
            phases.enable(false);
            print_phases(&sim, a.steps, rayon::current_num_threads());
        }
        Ok((
            wall,
            rates,
            sim.world.resource::<tissue_ecs::tissue::Beads>().len(),
            sim_builds(&sim) - builds0,
        ))
    });
    let _ = std::fs::remove_dir_all(&dir);
    let (wall, mut rates, beads, builds) = result?;
    if a.compare_unfused || a.compare_scalar {
        return Ok(ExitCode::SUCCESS);
    }
    rates.sort_by(f64::total_cmp);
    let rate = a.steps as f64 / wall;
    let median = rates[rates.len() / 2];
    let best = rates[rates.len() - 1];
    let bead_rate = rate * beads as f64;
    let peak = peak_memory();
    println!(
        "cells {} beads {beads} threads {threads}: {:.0} steps/s, {:.3e} bead-steps/s ({:.1}x the published code's {:.1e}), peak memory {}; segments of {} steps: median {:.3e}, best {:.3e} bead-steps/s; {builds} list builds ({} pair kernel); {}",
        a.cells,
        rate,
        bead_rate,
        bead_rate / a.published,
        a.published,
        memory_line(peak, before, beads),
        a.steps / segments,
        median * beads as f64,
        best * beads as f64,
        tissue_ecs::simd::pair_kernel_name(),
        host_steal(ticks[0], ticks[1]),
    );
    Ok(ExitCode::SUCCESS)
}

/// The process's resident memory without a tissue: measured after a tissue of 4 cells has run
/// 50 passive and 50 active steps, frames written, and been dropped, so that what the engine
/// needs whatever the size (its code, its threads' stacks, the writers' buffers) is counted and
/// the rest of the peak is what the bench's tissue costs.
fn program_memory(a: &BenchArgs, dir: &Path) -> Result<Option<u64>> {
    let warm_up = dir.with_extension("warm-up");
    {
        let mut sim = relaxed_tissue(&bench_scene(a, 4)?, &warm_up, 50)?;
        if let Some(f) = sim.advance(50, true) {
            anyhow::bail!("warm-up run failed: {f}");
        }
    }
    let _ = std::fs::remove_dir_all(&warm_up);
    Ok(resident_memory())
}

/// The bench line's memory: the peak, per bead, and per bead above [`program_memory`] (at small
/// sizes the program and its threads, about 8 MiB, dominate the peak).
fn memory_line(peak: Option<u64>, before: Option<u64>, beads: usize) -> String {
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    let per_bead = |b: u64| b as f64 / beads as f64;
    match (peak, before) {
        (Some(p), Some(b)) => format!(
            "{:.1} MiB ({:.0} B per bead; {:.0} B per bead above the {:.1} MiB held without a tissue)",
            mib(p),
            per_bead(p),
            per_bead(p.saturating_sub(b)),
            mib(b)
        ),
        (Some(p), None) => format!("{:.1} MiB ({:.0} B per bead)", mib(p), per_bead(p)),
        (None, _) => "unknown".into(),
    }
}

/// `bench --phases`: microseconds per timed step by step section, and per worker by phase of
/// the fused pass.
fn print_phases(sim: &Simulation, steps: u64, workers: usize) {
    let per_step = |d: std::time::Duration| d.as_secs_f64() * 1e6 / steps.max(1) as f64;
    let sets = sim
        .world
        .resource::<tissue_ecs::schedule::SetTimers>()
        .totals;
    let sections: Vec<String> = tissue_ecs::schedule::STEP_SETS
        .iter()
        .zip(sets)
        .map(|(set, d)| format!("{set:?} {:.1}", per_step(d)))
        .collect();
    println!("step sections, us per step: {}", sections.join(", "));
    let (passes, times) = tissue_ecs::kernels::PASS_PHASES.per_pass(workers);
    for (w, [forces, waiting, moving]) in times.iter().enumerate() {
        println!(
            "fused pass, worker {w}, us per pass ({passes} passes): forces {forces:.1}, waiting {waiting:.1}, moving {moving:.1}"
        );
    }
}

/// Neighbour-list builds so far.
fn sim_builds(sim: &Simulation) -> u64 {
    sim.world
        .resource::<tissue_ecs::tissue::StepState>()
        .list_builds
}

/// The bench's tissue of `scene`, writing to `dir`, after `relax` passive steps.
fn relaxed_tissue(scene: &LoadedScene, dir: &Path, relax: u64) -> Result<Simulation> {
    let mut sim = Simulation::new(scene, Some(dir), true)?;
    if let Some(f) = sim.advance(relax, false) {
        anyhow::bail!("relaxation failed: {f}");
    }
    Ok(sim)
}

/// The bench scene for `cells` cells of the bench's arguments.
fn bench_scene(a: &BenchArgs, cells: u32) -> Result<LoadedScene> {
    let side = 46.0 * (f64::from(cells) / 256.0).sqrt();
    let text = format!(
        "Scene(seed: 1, box: Periodic(side: {side}), cells: Random(count: {}, beads: {}),
           params: (k_adh: {}), neighbour: (skin: {}), stages: [Active(steps: {})],
           output: (frames: (trigger: Periodic(period: 5000)), observables: Periodic(period: 1000),
                    checkpoint: Never, flush: Periodic(period: 50000)))",
        cells, a.beads, a.k_adh, a.skin, a.steps
    );
    Ok(LoadedScene::from_text(
        PathBuf::from("(bench)"),
        &text,
        &[],
    )?)
}

/// `bench --against`: the `--cells` tissue and one of `other` cells, alternated in blocks of
/// equal bead-steps in one process, on `pool` (of `threads` workers), writing under `dir`.
fn bench_against(
    a: &BenchArgs,
    scene: &LoadedScene,
    other: u32,
    (pool, threads): (&rayon::ThreadPool, usize),
    dir: &Path,
) -> Result<ExitCode> {
    anyhow::ensure!(other >= 1, "--against needs at least one cell");
    let reference = bench_scene(a, other)?;
    let mut ticks = [None; 2];
    let result = pool.install(|| -> Result<([f64; 2], [usize; 2], u64)> {
        let mut sims = [
            relaxed_tissue(scene, &dir.join("a"), a.relax)?,
            relaxed_tissue(&reference, &dir.join("b"), a.relax)?,
        ];
        let beads = sims
            .each_ref()
            .map(|s| s.world.resource::<tissue_ecs::tissue::Beads>().len());
        // Blocks of the same bead-steps: 200 steps of the larger tissue.
        const BLOCK: u64 = 200;
        let per_block = BLOCK * beads[0].max(beads[1]) as u64;
        let steps = beads.map(|b| per_block.div_ceil(b.max(1) as u64));
        let blocks = (a.steps / BLOCK).max(2);
        ticks[0] = host_cpu_ticks();
        let seconds = total(&alternate_blocks(blocks, |k| {
            sims[k].advance(steps[k], true)
        })?);
        ticks[1] = host_cpu_ticks();
        let rates = [0, 1].map(|k| (blocks * steps[k]) as f64 * beads[k] as f64 / seconds[k]);
        Ok((rates, beads, blocks))
    });
    let _ = std::fs::remove_dir_all(dir);
    let ([rate, reference_rate], [beads, reference_beads], blocks) = result?;
    println!(
        "{blocks} blocks alternated, threads {threads}: cells {} ({beads} beads) {rate:.3e}, cells {other} ({reference_beads} beads) {reference_rate:.3e} bead-steps/s, ratio {:.3}; {}",
        a.cells,
        rate / reference_rate,
        host_steal(ticks[0], ticks[1]),
    );
    Ok(ExitCode::SUCCESS)
}

/// `rounds` rounds of one block of each of two runs, `advance(0)` and `advance(1)`, in the order
/// 0 1, 1 0, 0 1, ... (A B B A: a drift, of the host's speed or of the runs' own, then favours
/// neither side over two rounds), timed: each run's seconds in all, or the first fault.
fn alternate_blocks(
    rounds: u64,
    mut advance: impl FnMut(usize) -> Option<tissue_ecs::tissue::Fault>,
) -> Result<Vec<[f64; 2]>> {
    let mut seconds = Vec::with_capacity(rounds as usize);
    for round in 0..rounds {
        let order = if round % 2 == 0 { [0, 1] } else { [1, 0] };
        let mut pair = [0.0; 2];
        for k in order {
            let t = Instant::now();
            if let Some(f) = advance(k) {
                anyhow::bail!("timed run failed: {f}");
            }
            pair[k] = t.elapsed().as_secs_f64();
        }
        seconds.push(pair);
    }
    Ok(seconds)
}

/// Each run's seconds over all rounds of [`alternate_blocks`].
fn total(rounds: &[[f64; 2]]) -> [f64; 2] {
    rounds
        .iter()
        .fold([0.0; 2], |t, r| [t[0] + r[0], t[1] + r[1]])
}

/// `bench --against-threads`: the tissue relaxed and run on `pool` (of `threads` workers) and,
/// separately, on a pool of `other` workers, in alternated 200-step blocks, writing under `dir`.
fn bench_against_threads(
    a: &BenchArgs,
    scene: &LoadedScene,
    (pool, threads): (&rayon::ThreadPool, usize),
    other: usize,
    dir: &Path,
) -> Result<ExitCode> {
    anyhow::ensure!(other >= 1, "--against-threads needs at least one thread");
    let (other_pool, other) = worker_pool(Some(other))?;
    let pools = [pool, &other_pool];
    let mut sims = Vec::with_capacity(2);
    for (k, p) in pools.iter().enumerate() {
        sims.push(p.install(|| relaxed_tissue(scene, &dir.join(["a", "b"][k]), a.relax))?);
    }
    const BLOCK: u64 = 200;
    let blocks = (a.steps / BLOCK).max(2);
    let mut ticks = [host_cpu_ticks(), None];
    let seconds = alternate_blocks(blocks, |k| {
        let sim = &mut sims[k];
        pools[k].install(|| sim.advance(BLOCK, true))
    });
    ticks[1] = host_cpu_ticks();
    let bits = |sim: &Simulation| {
        let b = sim.world.resource::<tissue_ecs::tissue::Beads>();
        let mut v: Vec<u64> = b.x.iter().map(|x| x.to_bits()).collect();
        v.extend(b.y.iter().map(|y| y.to_bits()));
        v
    };
    let same = bits(&sims[0]) == bits(&sims[1]);
    let beads = sims[0].world.resource::<tissue_ecs::tissue::Beads>().len();
    drop(sims);
    let _ = std::fs::remove_dir_all(dir);
    let rates = total(&seconds?).map(|s| (blocks * BLOCK) as f64 * beads as f64 / s);
    println!(
        "{blocks} blocks alternated, cells {} ({beads} beads): {threads} threads {:.3e}, {other} threads {:.3e} bead-steps/s, ratio {:.3}; same bits: {}; {}",
        a.cells,
        rates[0],
        rates[1],
        rates[0] / rates[1],
        if same { "yes" } else { "NO" },
        host_steal(ticks[0], ticks[1]),
    );
    anyhow::ensure!(
        same,
        "the runs on {threads} and {other} threads ended with different bits"
    );
    Ok(ExitCode::SUCCESS)
}

/// `bench --compare-unfused` and `--compare-scalar`: alternating 200-step blocks with two
/// settings, `set(sim, true)` for the first of `names` and `set(sim, false)` for the second.
///
/// The blocks run in the order A B B A A B B A ... ([`alternate_blocks`], an even number of
/// rounds), not A B A B: one simulation runs both settings, and its own speed drifts as it goes
/// (right after the passive stage the list is rebuilt more and more often as the cells start to
/// move), and with A B A B, A would always run 200 steps earlier than its B
/// (`docs/performance.md` has the bias this removes).
fn compare(
    sim: &mut Simulation,
    steps: u64,
    names: [&str; 2],
    mut set: impl FnMut(&mut Simulation, bool),
) -> Result<()> {
    const BLOCK: u64 = 200;
    let rounds = (steps / BLOCK / 2).max(2) / 2 * 2;
    let ticks = host_cpu_ticks();
    let per_round = alternate_blocks(rounds, |k| {
        set(sim, k == 0);
        sim.advance(BLOCK, true)
    })?;
    let steal = host_steal(ticks, host_cpu_ticks());
    let seconds = total(&per_round);
    let beads = sim.world.resource::<tissue_ecs::tissue::Beads>().len() as f64;
    // Each round runs one block of each setting.
    let bead_steps = (rounds * BLOCK) as f64 * beads;
    let [a, b] = names;
    // The ratio per round (the second setting's time over the first's), its median and
    // quartiles: what a drift of the host touches least.
    let mut ratios: Vec<f64> = per_round.iter().map(|r| r[1] / r[0]).collect();
    ratios.sort_by(f64::total_cmp);
    let q = |p: f64| ratios[((ratios.len() - 1) as f64 * p).round() as usize];
    let cycles = |s: f64| match nominal_mhz() {
        Some(mhz) => format!("{:.1}", s * mhz * 1e6 / bead_steps),
        None => "?".into(),
    };
    println!(
        "{rounds} x {BLOCK} steps each: {a} {:.3e}, {b} {:.3e} bead-steps/s ({} and {} cycles per bead-step at the nominal clock), {a}/{b} {:.3}; per round: median {:.3} (quartiles {:.3}-{:.3}); {steal}",
        bead_steps / seconds[0],
        bead_steps / seconds[1],
        cycles(seconds[0]),
        cycles(seconds[1]),
        seconds[1] / seconds[0],
        q(0.5),
        q(0.25),
        q(0.75),
    );
    Ok(())
}

/// The processor's nominal clock in MHz (`cpu MHz` of `/proc/cpuinfo`), if known: what cycles
/// per bead-step are quoted at, as `perf stat` has no cycle counter in most virtual machines.
fn nominal_mhz() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("cpu MHz"))?;
    line.split(':').nth(1)?.trim().parse().ok()
}
