//! One writer per run directory: a run holds `RUN_DIR/run.lock` for as long as it writes.
//!
//! The lock file names its holder (host, pid, start time) in JSON. It is created atomically (a
//! complete temporary file hard-linked into place, so no reader ever sees it half written) and
//! held with an exclusive `flock` where the file system has one. A second process on the same
//! directory is refused with the holder's name. A lock left behind by a dead process (SIGKILL, a
//! node that rebooted) is taken over with a note: on the same host when the recorded process no
//! longer exists, on another host only when the caller says so (`--break-lock`), because a
//! process there cannot be checked from here.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

static TMP_COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The lock file's name inside a run directory.
pub const LOCK_FILE: &str = "run.lock";

/// Who holds a lock, as written in the lock file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// Host name.
    pub host: String,
    /// Process id on that host.
    pub pid: u32,
    /// When the lock was taken (RFC 3339, UTC).
    pub started: String,
    /// The process's start time in clock ticks since boot (Linux), to tell a reused pid apart.
    #[serde(default)]
    pub process_start: Option<u64>,
    /// The host's boot id (Linux): a lock from an earlier boot is stale.
    #[serde(default)]
    pub boot_id: Option<String>,
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "pid {} on host {} since {}",
            self.pid, self.host, self.started
        )
    }
}

impl Holder {
    /// This process.
    #[must_use]
    pub fn this_process() -> Self {
        let pid = std::process::id();
        Self {
            host: host_name(),
            pid,
            started: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
            process_start: process_start(pid),
            boot_id: boot_id(),
        }
    }

    /// Whether this holder is a process of this host that still runs (`None`: another host, or
    /// this host cannot tell).
    #[must_use]
    pub fn alive_here(&self) -> Option<bool> {
        if self.host != host_name() {
            return None;
        }
        if let (Some(a), Some(b)) = (&self.boot_id, boot_id())
            && *a != b
        {
            return Some(false);
        }
        if !Path::new("/proc/self/stat").exists() {
            return None;
        }
        match (process_start(self.pid), self.process_start) {
            (None, _) => Some(false),
            (Some(now), Some(then)) => Some(now == then),
            (Some(_), None) => Some(true),
        }
    }
}

/// Why a run directory cannot be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// A live process holds the lock of the run directory.
    #[error(
        "{0}: another process is writing this run ({1}; lock file {0}/run.lock): wait for it to end or stop it"
    )]
    Held(PathBuf, Holder),
    /// The lock of the run directory is held from another host, which cannot be checked here.
    #[error(
        "{0}: the run is locked by {1}, another host, which this host cannot check; if that process is gone, pass --break-lock"
    )]
    OtherHost(PathBuf, Holder),
    /// A file operation failed.
    #[error("{0}: {1}")]
    Io(PathBuf, #[source] std::io::Error),
}

/// An exclusive lock on a run directory, released (and its file removed) on drop.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    file: File,
    holder: Holder,
}

impl RunLock {
    /// Locks `dir` (which must exist). `break_other_host` takes over a lock from another host.
    /// Returns the lock and, when a stale lock was taken over, a note saying whose.
    ///
    /// # Errors
    /// [`LockError::Held`] when a live process holds it, [`LockError::OtherHost`] for a lock from
    /// another host without `break_other_host`, [`LockError::Io`] when the file cannot be written.
    pub fn acquire(
        dir: &Path,
        break_other_host: bool,
    ) -> Result<(Self, Option<String>), LockError> {
        let path = dir.join(LOCK_FILE);
        let me = Holder::this_process();
        let text = serde_json::to_string_pretty(&me).unwrap_or_default() + "\n";
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| LockError::Io(p, source)
        };
        let locked = |file: File, note: Option<String>| {
            let (path, holder) = (path.clone(), me.clone());
            Ok((Self { path, file, holder }, note))
        };
        let held = |holder: Holder| LockError::Held(dir.to_path_buf(), holder);
        // A few rounds cover a holder that releases between our looking and our taking.
        for _ in 0..8 {
            let n = TMP_COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let tmp = dir.join(format!(".run.lock.{}.{n}.tmp", me.pid));
            let mut file = File::create(&tmp).map_err(io(&tmp))?;
            file.write_all(text.as_bytes()).map_err(io(&tmp))?;
            file.sync_all().map_err(io(&tmp))?;
            let _ = file.try_lock();
            let linked = fs::hard_link(&tmp, &path);
            let _ = fs::remove_file(&tmp);
            match linked {
                Ok(()) => {
                    return locked(file, None);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(_) => {
                    // No hard links on this file system: an exclusive create instead.
                    drop(file);
                    match OpenOptions::new().write(true).create_new(true).open(&path) {
                        Ok(mut f) => {
                            let _ = f.try_lock();
                            f.write_all(text.as_bytes()).map_err(io(&path))?;
                            f.sync_all().map_err(io(&path))?;
                            return locked(f, None);
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                        Err(e) => return Err(io(&path)(e)),
                    }
                }
            }
            // A lock file exists: is its holder alive?
            let mut file = match OpenOptions::new().read(true).write(true).open(&path) {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(io(&path)(e)),
            };
            let flocked = match file.try_lock() {
                Ok(()) => true,
                Err(fs::TryLockError::WouldBlock) => {
                    let holder = read_holder(&mut file).unwrap_or_else(unknown_holder);
                    return Err(held(holder));
                }
                Err(fs::TryLockError::Error(_)) => false,
            };
            if flocked && !same_file(&file, &path) {
                continue; // released and removed meanwhile
            }
            let holder = read_holder(&mut file);
            let note = match &holder {
                None => format!("{}: took over an unreadable lock file", dir.display()),
                Some(h) => match h.alive_here() {
                    Some(true) => {
                        return Err(held(h.clone()));
                    }
                    Some(false) => format!(
                        "{}: took over the lock of {h}, which no longer runs",
                        dir.display()
                    ),
                    None if break_other_host => {
                        format!("{}: broke the lock of {h} (--break-lock)", dir.display())
                    }
                    None => {
                        return Err(LockError::OtherHost(dir.to_path_buf(), h.clone()));
                    }
                },
            };
            file.set_len(0).map_err(io(&path))?;
            file.rewind().map_err(io(&path))?;
            file.write_all(text.as_bytes()).map_err(io(&path))?;
            file.sync_all().map_err(io(&path))?;
            return locked(file, Some(note));
        }
        let holder = File::open(&path)
            .ok()
            .and_then(|mut f| read_holder(&mut f))
            .unwrap_or_else(unknown_holder);
        Err(held(holder))
    }

    /// Who this lock says holds it (this process).
    #[must_use]
    pub fn holder(&self) -> &Holder {
        &self.holder
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Only our own file: a lock broken by another host's process is theirs now.
        if same_file(&self.file, &self.path) {
            let _ = fs::remove_file(&self.path);
        }
        let _ = self.file.unlock();
    }
}

fn unknown_holder() -> Holder {
    Holder {
        host: "(unknown)".into(),
        pid: 0,
        started: "(unknown)".into(),
        process_start: None,
        boot_id: None,
    }
}

fn read_holder(file: &mut File) -> Option<Holder> {
    let mut text = String::new();
    file.rewind().ok()?;
    file.read_to_string(&mut text).ok()?;
    serde_json::from_str(&text).ok()
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// This host's name (`/proc/sys/kernel/hostname`, else `$HOSTNAME`).
#[must_use]
pub fn host_name() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

fn boot_id() -> Option<String> {
    fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .ok()
        .map(|s| s.trim().to_string())
}

/// Field 22 of `/proc/PID/stat` (start time in clock ticks since boot), if the process exists.
fn process_start(pid: u32) -> Option<u64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_directory_is_refused_until_the_first_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let (first, note) = RunLock::acquire(dir.path(), false).unwrap();
        assert!(note.is_none());
        assert!(dir.path().join(LOCK_FILE).exists());
        let err = RunLock::acquire(dir.path(), false).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, LockError::Held { .. }), "{msg}");
        assert!(
            msg.contains(&format!("pid {}", std::process::id())),
            "{msg}"
        );
        drop(first);
        assert!(!dir.path().join(LOCK_FILE).exists());
        let (_again, note) = RunLock::acquire(dir.path(), false).unwrap();
        assert!(note.is_none());
    }

    fn write_lock(dir: &Path, h: &Holder) {
        fs::write(dir.join(LOCK_FILE), serde_json::to_string(h).unwrap()).unwrap();
    }

    #[test]
    fn a_lock_of_a_dead_process_on_this_host_is_taken_over_with_a_note() {
        let dir = tempfile::tempdir().unwrap();
        let mut dead = Holder::this_process();
        // A process start time that this pid does not have: the recorded process is gone.
        dead.process_start = dead.process_start.map(|t| t + 1).or(Some(1));
        dead.pid = std::process::id();
        write_lock(dir.path(), &dead);
        let (lock, note) = RunLock::acquire(dir.path(), false).unwrap();
        let note = note.expect("a note");
        assert!(note.contains("no longer runs"), "{note}");
        let on_disk: Holder =
            serde_json::from_str(&fs::read_to_string(dir.path().join(LOCK_FILE)).unwrap()).unwrap();
        assert_eq!(&on_disk, lock.holder());
    }

    #[test]
    fn a_lock_from_another_host_needs_break_lock() {
        let dir = tempfile::tempdir().unwrap();
        let mut other = Holder::this_process();
        other.host = "some-other-node".into();
        write_lock(dir.path(), &other);
        let err = RunLock::acquire(dir.path(), false).unwrap_err();
        assert!(matches!(err, LockError::OtherHost { .. }), "{err}");
        assert!(err.to_string().contains("--break-lock"));
        assert!(err.to_string().contains("some-other-node"));
        let (_lock, note) = RunLock::acquire(dir.path(), true).unwrap();
        assert!(note.unwrap().contains("--break-lock"));
    }

    #[test]
    fn a_live_holder_without_flock_is_still_refused() {
        // The lock file of a live process (this one) that holds no flock, as on a file system
        // without flock: refused on the recorded pid and start time alone.
        let dir = tempfile::tempdir().unwrap();
        write_lock(dir.path(), &Holder::this_process());
        let err = RunLock::acquire(dir.path(), false).unwrap_err();
        assert!(matches!(err, LockError::Held { .. }), "{err}");
    }
}
