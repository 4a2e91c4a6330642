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

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// Regions with nested joins, each after the workers were asked to keep polling, on pools
    /// of 2 to 4 threads (more than the cores here): every region completes, with the serial
    /// result. A poller caught inside another job's wait would show as a hang.
    #[test]
    fn kept_workers_finish_every_region_with_the_serial_result() {
        let region = |k: u64| {
            let (a, b) = rayon::join(
                || (0..20_000u64).into_par_iter().map(|i| i ^ k).sum::<u64>(),
                || (0..5_000u64).into_par_iter().map(|i| i * k).sum::<u64>(),
            );
            a.wrapping_add(b)
        };
        let serial: Vec<u64> = (0..300)
            .map(|k| (0..20_000u64).map(|i| i ^ k).sum::<u64>().wrapping_add((0..5_000u64).map(|i| i * k).sum()))
            .collect();
        for threads in [2, 3, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let got: Vec<u64> = pool.install(|| {
                (0..300)
                    .map(|k| {
                        keep_workers_awake();
                        region(k)
                    })
                    .collect()
            });
            assert_eq!(got, serial, "{threads} threads");
        }
    }
}
