//! A test hook: `BELTRAMI_CRASH_AT=<point>` makes the process abort (as `kill -9` would stop
//! it: no unwinding, no drain) when a recorded job reaches that point, so that the crash tests
//! can stop the server exactly there. Unset (always, outside those tests), it does nothing.
//!
//! The points, in a job's order: `after-commit` (the job's record is committed, its 202 not yet
//! sent), `mid-solve` (an attempt's start is committed, on the compute thread before the
//! computation), `before-result` (computed and rendered, nothing of it stored), `after-result`
//! (the result is committed, the job not yet marked finished in memory).

use std::sync::OnceLock;

/// Where [`crash_point`] may abort.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrashPoint {
    AfterCommit,
    MidSolve,
    BeforeResult,
    AfterResult,
}

impl CrashPoint {
    fn name(self) -> &'static str {
        match self {
            CrashPoint::AfterCommit => "after-commit",
            CrashPoint::MidSolve => "mid-solve",
            CrashPoint::BeforeResult => "before-result",
            CrashPoint::AfterResult => "after-result",
        }
    }
}

/// The point named by `BELTRAMI_CRASH_AT`, read once.
fn armed() -> Option<CrashPoint> {
    static ARMED: OnceLock<Option<CrashPoint>> = OnceLock::new();
    *ARMED.get_or_init(|| {
        let name = std::env::var("BELTRAMI_CRASH_AT").ok()?;
        let point = [
            CrashPoint::AfterCommit,
            CrashPoint::MidSolve,
            CrashPoint::BeforeResult,
            CrashPoint::AfterResult,
        ]
        .into_iter()
        .find(|p| p.name() == name);
        if point.is_none() {
            tracing::warn!(name, "BELTRAMI_CRASH_AT names no crash point; ignored");
        }
        point
    })
}

/// Aborts the process if `BELTRAMI_CRASH_AT` names `point`.
pub(super) fn crash_point(point: CrashPoint) {
    if armed() == Some(point) {
        eprintln!("BELTRAMI_CRASH_AT={}: aborting (test hook)", point.name());
        std::process::abort();
    }
}
