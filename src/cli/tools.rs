//! The commands on a run directory after (or without) a run: analyse it, draw it, export it.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;

use crate::cli::args::{AnalyzeArgs, ExportArgs, RenderArgs};
use crate::terminal_bar;

pub(crate) fn analyze(a: &AnalyzeArgs) -> Result<ExitCode> {
    let config = tissue_ecs::analysis::run::Reanalysis {
        from: a.from,
        to: a.to,
        probes: a.probe.clone(),
        fluid_threshold: a.fluid_threshold,
        phase_rule: a.phase_rule,
        t1_persist: a.t1_persist,
        displacement_lag: a.displacement_lag,
    }
    .config(&a.dir)?;
    let s = tissue_ecs::analysis::run::analyze(&a.dir, config, a.out.clone())?;
    println!("{}: {s}", a.dir.display());
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn export(a: &ExportArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let bar = terminal_bar(0, "{pos} frames written");
    let opts = tissue_ecs::export::VtkOptions {
        from: a.from,
        to: a.to,
        every: a.every,
        images: a.images,
    };
    let report = tissue_ecs::export::export_vtk(&a.dir, &opts, &a.vtk, &mut |done| {
        if let Some(bar) = &bar {
            bar.set_position(done as u64);
        }
    })?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some(status) = &report.unfinished {
        eprintln!(
            "warning: {} is not completed (status {status}); its frames are exported as far as they were written",
            a.dir.display()
        );
    }
    println!(
        "{}: {} frames (steps {} - {}), {:.1} MB in {:.1} s; open cells.pvd (and bonds.pvd) in ParaView",
        a.vtk.display(),
        report.frames,
        report.steps.0,
        report.steps.1,
        report.bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn render(a: &RenderArgs) -> Result<ExitCode> {
    let opts = tissue_ecs::render::RenderOptions {
        step: a.step,
        color: a.color,
        size: a.size,
        trajectories: a.trajectories,
        arrows: a.arrows,
        from: a.from,
        rosettes: a.rosettes,
    };
    if let Some(file) = &a.movie {
        anyhow::ensure!(a.every >= 1, "--every must be at least 1");
        let started = Instant::now();
        let bar = terminal_bar(0, "{pos}/{len} frames");
        let m = tissue_ecs::render::MovieOptions {
            from: a.from,
            to: a.to,
            every: a.every,
            fps: a.fps,
        };
        let report = tissue_ecs::render::movie(&a.dir, &opts, &m, file, &mut |done, total| {
            if let Some(bar) = &bar {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
        })?;
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let bytes = std::fs::metadata(file).map_or(0, |m| m.len());
        println!(
            "{}: {} frames of {}x{} ({}), {:.1} MB in {:.1} s",
            file.display(),
            report.frames,
            report.size.0,
            report.size.1,
            report.encoder,
            bytes as f64 / 1e6,
            started.elapsed().as_secs_f64()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| tissue_ecs::render::default_output(&a.dir, a.step, a.color));
    let step = tissue_ecs::render::render(&a.dir, &opts, &out)?;
    println!("step {step}: {}", out.display());
    Ok(ExitCode::SUCCESS)
}
