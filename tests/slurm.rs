//! `tissue-ecs slurm` on a real single-node Slurm: munged, slurmctld and slurmd started by the
//! test in a temporary directory (no systemd), a one-node slurm.conf from `slurmd -C`, a 4-point
//! sweep submitted with `--submit`, one of its tasks stopped by its time limit and resubmitted.
//!
//! Needs Debian's `slurmctld`, `slurmd`, `slurm-client` and `munge` (`.ci/run` installs them).
//! Without them the test is skipped with a one-line reason, or fails where `TISSUE_ECS_NO_SKIP=1`
//! (as in CI).

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use arrow_array::RecordBatch;

mod runner;
mod skip;

const BIN: &str = env!("CARGO_BIN_EXE_tissue-ecs");

/// A one-node Slurm cluster of this machine; its daemons are stopped on drop.
struct Cluster {
    dir: tempfile::TempDir,
    daemons: Vec<(&'static str, Child)>,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

impl Cluster {
    fn start() -> Option<Self> {
        let missing: Vec<&str> = ["munged", "slurmctld", "slurmd", "sbatch", "squeue"]
            .into_iter()
            .filter(|p| !have(p) && !Path::new("/usr/sbin").join(p).exists())
            .collect();
        if !missing.is_empty() {
            skip::skip(
                "slurm",
                &format!(
                    "no {missing:?} (apt-get install slurmctld slurmd slurm-client munge, as .ci/run does)"
                ),
            );
            return None;
        }
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().to_path_buf();
        let d = d.as_path();
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(d.join(sub)).unwrap();
        }
        let key = d.join("munge/munge.key");
        let bytes: Vec<u8> = (0..1024u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        std::fs::write(&key, bytes).unwrap();
        chmod(&key, 0o400);
        chmod(&d.join("munge"), 0o700);
        let socket = d.join("munge/munge.socket");
        let mut cluster = Self {
            dir,
            daemons: Vec::new(),
        };
        let munged = Command::new(sbin("munged"))
            .args(["-F", "-f"])
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!(
                "--pid-file={}",
                d.join("munge/munged.pid").display()
            ))
            .arg(format!("--log-file={}", d.join("log/munged.log").display()))
            .arg(format!("--seed-file={}", d.join("munge/seed").display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        cluster.daemons.push(("munged", munged));
        wait_for(Duration::from_secs(20), "munged's socket", || {
            socket.exists()
        });
        // The node as slurmd sees it: its name, CPUs, memory.
        let c = Command::new(sbin("slurmd")).arg("-C").output().unwrap();
        let node = String::from_utf8_lossy(&c.stdout)
            .lines()
            .next()
            .unwrap()
            .to_string();
        let name = node
            .split_whitespace()
            .next()
            .and_then(|w| w.strip_prefix("NodeName="))
            .unwrap()
            .to_string();
        let conf = format!(
            "ClusterName=tissuetest
SlurmctldHost={name}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort={}
SlurmdPort={}
AuthType=auth/munge
AuthInfo=socket={}
CredType=cred/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc={d}/log/jobcomp.log
KillWait=10
MinJobAge=600
{node} NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
",
            free_port(),
            free_port(),
            socket.display(),
            d = d.display(),
        );
        std::fs::write(d.join("slurm.conf"), conf).unwrap();
        for (daemon, args) in [("slurmctld", &["-D", "-i"][..]), ("slurmd", &["-D"][..])] {
            let log = std::fs::File::create(d.join(format!("log/{daemon}.out"))).unwrap();
            let child = Command::new(sbin(daemon))
                .args(args)
                .arg("-f")
                .arg(d.join("slurm.conf"))
                .stdout(log.try_clone().unwrap())
                .stderr(log)
                .spawn()
                .unwrap();
            cluster.daemons.push((daemon, child));
        }
        let c = &cluster;
        wait_for(Duration::from_secs(60), "an idle node (sinfo)", || {
            let o = c.slurm("sinfo", &["-h", "-o", "%T"]);
            String::from_utf8_lossy(&o.stdout).trim() == "idle"
        });
        Some(cluster)
    }

    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }

    /// A Slurm client command against this cluster.
    fn slurm(&self, program: &str, args: &[&str]) -> Output {
        Command::new(program)
            .env("SLURM_CONF", self.conf())
            .args(args)
            .output()
            .unwrap()
    }

    /// `tissue-ecs ARGS` with this cluster's configuration in the environment.
    fn tissue(&self, cwd: &Path, args: &[&str]) -> Output {
        Command::new(BIN)
            .current_dir(cwd)
            .env("SLURM_CONF", self.conf())
            .args(args)
            .output()
            .unwrap()
    }

    fn wait_idle(&self, timeout: Duration) {
        wait_for(timeout, "the queue to drain", || {
            let o = self.slurm("squeue", &["-h"]);
            o.status.success() && o.stdout.is_empty()
        });
    }

    /// The job-completion log: one line per finished job (array tasks included).
    fn jobcomp(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("log/jobcomp.log")).unwrap_or_default()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
        }
        for (name, child) in self.daemons.iter_mut().rev() {
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(10) {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            if child.try_wait().ok().flatten().is_none() {
                eprintln!("{name} did not stop on SIGTERM; killing it");
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

fn sbin(program: &str) -> PathBuf {
    let p = Path::new("/usr/sbin").join(program);
    if p.exists() { p } else { program.into() }
}

fn chmod(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

fn wait_for(timeout: Duration, what: &str, mut ready: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ready() {
        assert!(t.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Four points: three short, one long enough (about 65 s on one core here) that the signal 59 s
/// before a one-minute limit always stops it (slurmctld checks limits every 30 s, so the signal
/// comes within about 31 s).
const SWEEP: &str = "Scene(
    seed: 11,
    box: Periodic(side: 11.5),
    cells: Random(count: 16, beads: 20, radius: 0.6),
    stages: [Passive(steps: 500), Active(steps: 20000)],
    analysis: (from: 500),
    output: (
        frames: (trigger: Periodic(period: 500)),
        observables: Periodic(period: 500),
        checkpoint: Periodic(period: 100000),
    ),
    sweep: (points: [
        [(\"params.k_adh\", 0.01), (\"stages[1].steps\", 20000)],
        [(\"params.k_adh\", 1.0), (\"stages[1].steps\", 20000)],
        [(\"params.k_adh\", 10.0), (\"stages[1].steps\", 20000)],
        [(\"params.k_adh\", 3.0), (\"stages[1].steps\", 12000000)],
    ]),
)";

fn summary(out: &Path) -> Vec<RecordBatch> {
    tissue_ecs::output::read_table(&out.join("summary")).unwrap()
}

fn summary_column(out: &Path, name: &str) -> Vec<String> {
    let b = summary(out);
    let mut v = Vec::new();
    for batch in &b {
        let c = batch.column_by_name(name).unwrap();
        let s = arrow_array::cast::as_string_array(c);
        v.extend((0..arrow_array::Array::len(s)).map(|i| s.value(i).to_string()));
    }
    v
}

#[test]
fn a_sweep_runs_as_a_slurm_job_array_and_survives_its_time_limit() {
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let work = tempfile::tempdir().unwrap();
    let w = work.path();
    std::fs::write(w.join("sweep.ron"), SWEEP).unwrap();
    // The reference: the same sweep without Slurm, one point at a time, alongside.
    let reference = Command::new(BIN)
        .current_dir(w)
        .args(["scene", "sweep.ron", "--out", "local", "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    // First submission: a one-minute limit, told to checkpoint 59 s before it.
    let o = cluster.tissue(
        w,
        &[
            "slurm",
            "sweep.ron",
            "--out",
            "cluster",
            "--time",
            "1",
            "--signal-lead",
            "59",
            "--submit",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        printed.contains("array job") && printed.contains("(4 tasks)"),
        "{printed}"
    );
    let array_id = printed.split_whitespace().nth(2).unwrap().to_string();
    cluster.wait_idle(Duration::from_secs(240));
    let first_pass = started.elapsed();
    let out = w.join("cluster");
    let status = summary_column(&out, "status");
    assert_eq!(
        status,
        ["completed", "completed", "completed", "interrupted"],
        "after the time limit\n{}",
        cluster.jobcomp()
    );
    let summary_log = std::fs::read_to_string(out.join("slurm/logs/summary.log")).unwrap();
    assert!(
        summary_log.contains("3 completed, 1 interrupted"),
        "{summary_log}"
    );
    // Resubmission: the completed points are skipped, the stopped one resumes on two CPUs.
    let o = cluster.tissue(
        w,
        &[
            "slurm",
            "sweep.ron",
            "--out",
            "cluster",
            "--time",
            "10",
            "--cpus-per-task",
            "2",
            "--max-parallel",
            "1",
            "--submit",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    cluster.wait_idle(Duration::from_secs(400));
    let total = started.elapsed();
    let r = reference.wait_with_output().unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let local = w.join("local");
    // Every point completed, each exactly once, and the stopped one resumed from a checkpoint.
    assert_eq!(summary_column(&out, "status"), ["completed"; 4]);
    for k in 0..4 {
        let log = std::fs::read_to_string(out.join(format!("slurm/logs/point-{k}.log"))).unwrap();
        assert_eq!(
            log.matches(" completed in ").count(),
            1,
            "point {k}:\n{log}"
        );
        assert_eq!(
            log.matches("resumed from step").count(),
            usize::from(k == 3),
            "point {k}:\n{log}"
        );
    }
    let summary_log = std::fs::read_to_string(out.join("slurm/logs/summary.log")).unwrap();
    assert!(summary_log.contains("4 completed"), "{summary_log}");
    // Same rows as the sweep run without Slurm: every column but none left out.
    let (a, b) = (summary(&out), summary(&local));
    let rows = |t: &[RecordBatch]| t.iter().map(RecordBatch::num_rows).sum::<usize>();
    assert_eq!(rows(&a), 4);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.schema(), y.schema());
        for (k, f) in x.schema().fields().iter().enumerate() {
            assert_eq!(
                x.column(k).as_ref(),
                y.column(k).as_ref(),
                "column {}",
                f.name()
            );
        }
    }
    // The long point's tables, bit for bit.
    for table in [
        "cells",
        "observables",
        "analysis/diffusivity",
        "analysis/msd",
    ] {
        let p = Path::new("k_adh=3/steps=12000000/repeat=0").join(table);
        let (x, y) = (
            tissue_ecs::output::read_table(&out.join(&p)).unwrap(),
            tissue_ecs::output::read_table(&local.join(&p)).unwrap(),
        );
        let cat = |t: &[RecordBatch]| arrow_select_concat(t);
        assert_eq!(cat(&x), cat(&y), "{table}");
    }
    let comp = cluster.jobcomp();
    let line = |task: usize, state: &str| {
        comp.lines().any(|l| {
            l.contains(&format!("ArrayJobId={array_id} ArrayTaskId={task} "))
                && l.contains(&format!("JobState={state} "))
        })
    };
    for k in 0..3 {
        assert!(line(k, "COMPLETED"), "task {k}\n{comp}");
    }
    assert!(
        !line(3, "COMPLETED"),
        "the long task should have been stopped\n{comp}"
    );
    // The log the closing note quotes.
    println!(
        "slurm: first pass {:.0} s, whole test {:.0} s\n{comp}",
        first_pass.as_secs_f64(),
        total.as_secs_f64()
    );
}

/// A table's columns as (name, values as text; floats by their bits), for whole-table equality
/// whatever the part boundaries.
fn arrow_select_concat(t: &[RecordBatch]) -> Vec<(String, Vec<String>)> {
    use arrow_array::{
        Array, BooleanArray, Float32Array, Float64Array, Int32Array, Int64Array, StringArray,
    };
    let Some(first) = t.first() else {
        return Vec::new();
    };
    first
        .schema()
        .fields()
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let mut v = Vec::new();
            for b in t {
                let c = b.column(k).as_any();
                let n = b.num_rows();
                let cell = |i: usize| -> String {
                    if b.column(k).is_null(i) {
                        "null".into()
                    } else if let Some(a) = c.downcast_ref::<Float64Array>() {
                        format!("{:x}", a.value(i).to_bits())
                    } else if let Some(a) = c.downcast_ref::<Float32Array>() {
                        format!("{:x}", a.value(i).to_bits())
                    } else if let Some(a) = c.downcast_ref::<Int64Array>() {
                        a.value(i).to_string()
                    } else if let Some(a) = c.downcast_ref::<Int32Array>() {
                        a.value(i).to_string()
                    } else if let Some(a) = c.downcast_ref::<StringArray>() {
                        a.value(i).to_string()
                    } else if let Some(a) = c.downcast_ref::<BooleanArray>() {
                        a.value(i).to_string()
                    } else {
                        panic!("column {} of an unexpected type", f.name())
                    }
                };
                v.extend((0..n).map(cell));
            }
            (f.name().clone(), v)
        })
        .collect()
}

/// A growing tissue (divisions and deaths) at two adhesions, as a sweep.
fn growing_sweep(active: u64) -> String {
    format!(
        "Scene(seed: 21, box: Periodic(side: 14.0),
        cells: Random(count: 8, beads: 20, radius: 0.5), params: (k_adh: 5.0),
        stages: [Passive(steps: 500), Active(steps: {active})],
        growth: (rate: 0.07, check_every: 50, inhibit_below: 0.8, death_rate: 0.005,
                 random_start: true),
        output: (frames: (trigger: Periodic(period: 500)), observables: Periodic(period: 100),
                 flush: Periodic(period: 1300), checkpoint: Periodic(period: 700)),
        analysis: (from: 0),
        sweep: (points: [[(\"params.k_adh\", 1.0)], [(\"params.k_adh\", 5.0)]]))"
    )
}

/// A table's columns as (name, values as text), as [`arrow_select_concat`] gives them.
type TextColumns = Vec<(String, Vec<String>)>;

/// Every row of a run's tables that must survive any stop, as bits (frames, cells,
/// observables) and as text (lineage, and every table of the in-run analysis by name, floats
/// as their bits), in order.
fn run_rows(run: &Path) -> (Vec<Vec<u64>>, TextColumns, Vec<(String, TextColumns)>) {
    let bits = ["frames", "cells", "observables"]
        .iter()
        .flat_map(|t| runner::rows(run, t))
        .collect();
    let lineage = tissue_ecs::output::read_table(&run.join("lineage")).unwrap();
    let mut analysis: Vec<(String, TextColumns)> = std::fs::read_dir(run.join("analysis"))
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let t = tissue_ecs::output::read_table(&e.path()).unwrap();
                    (name, arrow_select_concat(&t))
                })
                .collect()
        })
        .unwrap_or_default();
    analysis.sort();
    (bits, arrow_select_concat(&lineage), analysis)
}

/// The newest checkpoint step of a run directory (0 without one).
fn newest_checkpoint(run: &Path) -> u64 {
    tissue_ecs::checkpoint::list(run)
        .iter()
        .filter_map(|p| {
            let name = p.file_stem()?.to_str()?;
            name.strip_prefix("ckpt-")?.parse().ok()
        })
        .max()
        .unwrap_or(0)
}

/// A growing tissue's sweep, submitted as a job array, killed at 20 random moments (SIGKILL to
/// every process of the job, and every fourth time a plain `scancel`: SIGTERM then SIGKILL
/// after KillWait, as at a time limit) and resubmitted after each: it ends with every row of
/// every point's frames, cells and observables, every lineage entry and every table of its
/// in-run analysis, as in the same sweep run without a stop. The longer version (200 stops):
/// `TISSUE_ECS_SOAK_KILLS=200 cargo test --release --test slurm killed_at_random`.
#[test]
fn a_growing_sweep_under_slurm_killed_at_random_moments_ends_as_one_that_never_stopped() {
    use rand::{RngExt, SeedableRng};
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let kills: u64 = std::env::var("TISSUE_ECS_SOAK_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let work = tempfile::tempdir().unwrap();
    let w = work.path();
    std::fs::write(w.join("grow.ron"), growing_sweep(8_000 * kills)).unwrap();
    let o = Command::new(BIN)
        .current_dir(w)
        .args(["scene", "grow.ron", "--out", "local", "--threads", "2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = w.join("cluster");
    let points = ["k_adh=1/repeat=0", "k_adh=5/repeat=0"];
    let progress = || {
        points
            .iter()
            .map(|p| newest_checkpoint(&out.join(p)))
            .sum::<u64>()
    };
    let submit = |time: &str| {
        let o = cluster.tissue(
            w,
            &[
                "slurm", "grow.ron", "--out", "cluster", "--time", time, "--submit",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let printed = String::from_utf8_lossy(&o.stdout).into_owned();
        printed.split_whitespace().nth(2).unwrap().to_string()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut advanced, mut before) = (0, 0);
    for k in 0..kills {
        let array = submit("10");
        wait_for(Duration::from_secs(60), "a running task", || {
            let o = cluster.slurm("squeue", &["-h", "-j", &array, "-t", "R", "-o", "%i"]);
            !o.stdout.is_empty()
        });
        std::thread::sleep(Duration::from_millis(rng.random_range(300..1000)));
        let o = if k % 4 == 3 {
            cluster.slurm("scancel", &[&array])
        } else {
            cluster.slurm("scancel", &["--signal=KILL", "--full", &array])
        };
        assert!(o.status.success(), "{}", stderr(&o));
        cluster.wait_idle(Duration::from_secs(60));
        // Whatever was written before the stop reads as tables.
        for p in points {
            for t in ["frames", "cells", "observables", "lineage"] {
                let dir = out.join(p).join(t);
                if dir.is_dir() {
                    tissue_ecs::output::read_table(&dir).unwrap();
                }
            }
        }
        let now = progress();
        advanced += u64::from(now > before);
        before = now;
    }
    submit("10");
    cluster.wait_idle(Duration::from_secs(300));
    assert!(
        advanced * 4 >= kills * 3,
        "only {advanced} of {kills} stops came after progress\n{}",
        cluster.jobcomp()
    );
    assert_eq!(summary_column(&out, "status"), ["completed"; 2]);
    for p in points {
        let (x, y) = (run_rows(&out.join(p)), run_rows(&w.join("local").join(p)));
        assert!(
            x.0 == y.0,
            "{p}: the rows differ from the sweep that never stopped"
        );
        assert_eq!(x.1, y.1, "{p}: lineage");
        assert!(
            x.2.iter().any(|t| t.0 == "diffusivity") && x.2.iter().any(|t| t.0 == "msd"),
            "{p}: the in-run analysis wrote its tables"
        );
        for (a, b) in x.2.iter().zip(&y.2) {
            assert_eq!(a.0, b.0, "{p}: the analysis tables");
            assert!(
                a.1 == b.1,
                "{p}: analysis/{} differs from the sweep that never stopped",
                a.0
            );
        }
        assert_eq!(x.2.len(), y.2.len(), "{p}: the analysis tables");
        assert!(
            x.1.iter()
                .any(|c| c.0 == "end" && c.1.iter().any(|v| v == "divided"))
        );
    }
    println!(
        "slurm soak: {kills} stops, {advanced} after progress\n{}",
        cluster.jobcomp()
    );
}

/// The boundary search of `tests/boundary.rs`: 25 cells, the threshold between the bracket's
/// ends, six runs in rounds of two.
const SEARCH: &str = "Scene(seed: 7, box: Periodic(side: 9.0),
  cells: Random(count: 25, beads: 16, radius: 0.6),
  params: (k_adh: 1.0, p_tilde: 0.3), stages: [Passive(steps: 1000), Active(steps: 30000)],
  output: (frames: (trigger: Periodic(period: 100)), checkpoint: Periodic(period: 2000)),
  analysis: (from: 0),
  boundary: (axis: \"params.k_adh\", bracket: (0.01, 100.0), max_runs: 6, batch: 2, threshold: 0.2))";

/// The state's runs (axis value and seed) and crossings.
fn search_answer(out: &Path) -> (serde_json::Value, serde_json::Value) {
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("boundary/state.json")).unwrap())
            .unwrap();
    (state["runs"].clone(), state["crossings"].clone())
}

/// A boundary search on Slurm: each round a job array and a planner job after it that plans and
/// submits the next round, until the search stops. Cancelled outright (array and planner) in
/// the middle and submitted again with the same command, it ends with the runs and the answer
/// of the search run locally.
#[test]
fn a_boundary_search_runs_round_by_round_on_slurm_and_survives_a_cancel() {
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let work = tempfile::tempdir().unwrap();
    let w = work.path();
    std::fs::write(w.join("search.ron"), SEARCH).unwrap();
    let o = Command::new(BIN)
        .current_dir(w)
        .args(["scene", "search.ron", "--out", "local", "--threads", "2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let submit = || {
        let o = cluster.tissue(
            w,
            &[
                "slurm",
                "search.ron",
                "--out",
                "cluster",
                "--time",
                "10",
                "--submit",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let printed = submit();
    assert!(
        printed.contains("array job")
            && printed.contains("(2 tasks)")
            && printed.contains("planner job"),
        "{printed}"
    );
    // Cancel everything once the second round's runs are running.
    let out = w.join("cluster");
    wait_for(Duration::from_secs(120), "the second round", || {
        search_answer(&out)
            .0
            .as_array()
            .is_some_and(|r| r.len() >= 4)
    });
    let o = cluster.slurm("squeue", &["-h", "-o", "%A"]);
    let jobs: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .map(str::to_string)
        .collect();
    if !jobs.is_empty() {
        let mut args = vec!["--signal=KILL", "--full"];
        args.extend(jobs.iter().map(String::as_str));
        // A job that ended between squeue and scancel makes scancel fail for it: then there is
        // nothing to cancel, and what follows checks the search all the same.
        let o = cluster.slurm("scancel", &args);
        let said = String::from_utf8_lossy(&o.stderr);
        let gone =
            said.contains("Invalid job id") || said.contains("already completing or completed");
        assert!(o.status.success() || gone, "{}", stderr(&o));
    }
    cluster.wait_idle(Duration::from_secs(60));
    // The same command again goes on where the search was.
    submit();
    wait_for(Duration::from_secs(300), "the search to stop", || {
        search_answer(&out).1[0]["status"].is_string()
    });
    cluster.wait_idle(Duration::from_secs(120));
    let deff = |o: &Path| -> Vec<String> {
        (0..6)
            .map(|k| {
                let run = o.join(format!("runs/run={k:04}"));
                let b = tissue_ecs::output::read_table(&run.join("analysis/diffusivity")).unwrap();
                let c = b[0].column_by_name("d_eff").unwrap();
                let a = arrow_array::cast::as_primitive_array::<arrow_array::types::Float64Type>(c);
                let m: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(run.join("manifest.json")).unwrap(),
                )
                .unwrap();
                let resumed = m["resumed_from_steps"].clone();
                format!(
                    "{k}: {:?} resumed {resumed} rows {}",
                    a.value(0),
                    b.iter().map(RecordBatch::num_rows).sum::<usize>()
                ) + &std::fs::read_to_string(o.join(format!("slurm/logs/point-{k}.log")))
                    .unwrap_or_default()
            })
            .collect()
    };
    assert_eq!(
        search_answer(&out),
        search_answer(&w.join("local")),
        "cluster {:?}\nlocal {:?}\n{}",
        deff(&out),
        deff(&w.join("local")),
        std::fs::read_to_string(out.join("slurm/logs/planner.log")).unwrap_or_default()
    );
    let log = std::fs::read_to_string(out.join("slurm/logs/planner.log")).unwrap_or_default();
    assert!(log.contains("round"), "{log}");
    // Submitted once more, a stopped search has nothing to do.
    assert!(submit().contains("search done"));
    println!("slurm boundary search\n{}", cluster.jobcomp());
}
