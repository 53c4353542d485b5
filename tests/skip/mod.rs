//! Tests that need a program a fresh machine may not have (Slurm's daemons, ffmpeg).

use std::io::Write;

/// The variable that turns every such skip into a failure; `.ci/run` sets it, so CI always runs
/// these tests.
pub const NO_SKIP: &str = "TISSUE_ECS_NO_SKIP";

/// Skips the part of a test that needs `what`, with a one-line `reason` on the terminal, or fails
/// with it when `TISSUE_ECS_NO_SKIP=1`.
///
/// The line goes straight to stderr, which the test harness does not capture, so it shows in the
/// summary of `cargo test` even when the test passes.
pub fn skip(what: &str, reason: &str) {
    assert!(
        std::env::var(NO_SKIP).map_or(true, |v| v != "1"),
        "{what}: {reason} ({NO_SKIP}=1 makes this a failure)"
    );
    let _ = writeln!(std::io::stderr(), "SKIPPED {what}: {reason}");
}
