//! Fault injection for the crash tests. With `BIOFILM_ABORT_AT_WRITE=N` in the environment the
//! process aborts — as `kill -9` would: no unwinding, no destructors, no flush — in the middle of
//! its N-th atomic file write (checkpoints, tables, summaries; see
//! [`crate::files::write_atomic`]), after half of the temporary file's bytes are written. Unset,
//! it costs one relaxed atomic increment per atomic write.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that arms the fault.
pub const ABORT_AT_WRITE: &str = "BIOFILM_ABORT_AT_WRITE";

/// Atomic writes started by this process.
static WRITES: AtomicU64 = AtomicU64::new(0);

/// Counts one atomic write; true when it is the one to abort in.
pub fn abort_in_this_write() -> bool {
    static ARMED: OnceLock<Option<u64>> = OnceLock::new();
    let armed = *ARMED.get_or_init(|| std::env::var(ABORT_AT_WRITE).ok().and_then(|v| v.parse().ok()));
    let n = WRITES.fetch_add(1, Ordering::Relaxed) + 1;
    armed == Some(n)
}
