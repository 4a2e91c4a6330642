//! Keeps a thread pool's other workers awake through work made of many short parallel regions
//! with serial code between them (the time steps of a run).
//!
//! A rayon worker that finds no job for a few microseconds goes to sleep, and waking it costs
//! far more than the wait: on a 2-core virtual machine a serial gap of 10–100 µs between two
//! regions added 25–80 µs to the next one (a `futex` wake-up across virtual CPUs), against
//! 4–10 µs with the worker kept polling. A step has about eight such regions.

use rayon::Yield;
use std::cell::Cell;
use std::time::{Duration, Instant};

/// How long a kept worker may find no job before it returns to the pool (and may sleep): far
/// longer than the serial gaps of a step and the gap between two steps, short enough that a
/// poller caught inside another job's wait (rayon does not say where a stolen job runs) delays
/// that job by no more than this.
const MAX_IDLE: Duration = Duration::from_millis(1);

thread_local! {
    /// Whether this thread is already polling (a nested poller returns at once).
    static POLLING: Cell<bool> = const { Cell::new(false) };
}

/// On the current pool (call it inside `install`), has every other worker poll for jobs instead
/// of sleeping until it has found none for [`MAX_IDLE`]. Which worker runs a job never changes
/// what the job computes, so results do not depend on it.
pub(crate) fn keep_workers_awake() {
    let n = rayon::current_num_threads();
    let Some(owner) = rayon::current_thread_index() else { return };
    for _ in 1..n {
        rayon::spawn(move || {
            if rayon::current_thread_index() == Some(owner) || POLLING.get() {
                return;
            }
            POLLING.set(true);
            let mut idle_since: Option<Instant> = None;
            loop {
                match rayon::yield_now() {
                    Some(Yield::Executed) => idle_since = None,
                    _ => {
                        if idle_since.get_or_insert_with(Instant::now).elapsed() > MAX_IDLE {
                            break;
                        }
                        std::thread::yield_now();
                    }
                }
            }
            POLLING.set(false);
        });
    }
}
