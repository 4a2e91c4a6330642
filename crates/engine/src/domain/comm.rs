//! The messages a decomposed run sends between ranks, behind one small trait.
//!
//! A decomposed run needs two operations only: a pairwise exchange with a neighbour (send one
//! buffer to a rank, receive one from another) and a gather of every rank's buffer on every
//! rank, in rank order. The reductions are built on them and add in a fixed order (a sum goes
//! up a binomial tree and back down), so they do not depend on how the MPI library combines
//! values, and every rank holds the same bits. [`ThreadComm`] runs the ranks as threads of one process
//! (tests, and a decomposed run without MPI); with the cargo feature `mpi`, `MpiComm`
//! runs them as MPI processes. Every rank must call the operations in the same order.

use std::sync::mpsc::{Receiver, Sender, channel};

/// A group of ranks that exchange buffers of f64 (tags and counts travel as exact integers
/// below 2^53).
pub trait Comm {
    /// This rank's index, `0..size`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Sends `data` to rank `to` and returns what rank `from` sent to this one in the matching
    /// call (no deadlock however the ranks pair up).
    fn exchange(&self, to: usize, data: &[f64], from: usize) -> Vec<f64>;
    /// Every rank's `data`, indexed by rank, on every rank.
    fn all_gather(&self, data: &[f64]) -> Vec<Vec<f64>>;

    /// The element-wise sum of every rank's `data` (all of one length), the same bits on every
    /// rank: partial sums go up a binomial tree to rank 0 in a fixed order (rank r adds what
    /// r + 1, r + 2, r + 4, … hold) and the total comes back down the same tree, 2 log2(P)
    /// messages in all instead of an all-gather of P buffers.
    fn sum(&self, data: &[f64]) -> Vec<f64> {
        let (rank, size) = (self.rank(), self.size());
        let mut total = data.to_vec();
        let mut step = 1;
        while step < size {
            if rank % (2 * step) == step {
                self.exchange(rank - step, &total, rank - step);
            } else if rank.is_multiple_of(2 * step) && rank + step < size {
                let part = self.exchange(rank + step, &[], rank + step);
                for (t, x) in total.iter_mut().zip(&part) {
                    *t += x;
                }
            }
            step *= 2;
        }
        while step > 1 {
            step /= 2;
            if rank.is_multiple_of(2 * step) && rank + step < size {
                self.exchange(rank + step, &total, rank + step);
            } else if rank % (2 * step) == step {
                total = self.exchange(rank - step, &[], rank - step);
            }
        }
        total
    }

    /// The largest of every rank's `x`.
    fn max(&self, x: f64) -> f64 {
        self.all_gather(&[x]).iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Ranks as threads of one process, joined by channels.
pub struct ThreadComm {
    rank: usize,
    to: Vec<Sender<Vec<f64>>>,
    from: Vec<Receiver<Vec<f64>>>,
}

impl ThreadComm {
    /// One communicator per rank of a group of `n`, to be moved into one thread each.
    pub fn group(n: usize) -> Vec<ThreadComm> {
        // channels[a][b] carries messages from rank a to rank b.
        let mut senders: Vec<Vec<Option<Sender<Vec<f64>>>>> = (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        let mut receivers: Vec<Vec<Option<Receiver<Vec<f64>>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        for a in 0..n {
            for b in 0..n {
                let (s, r) = channel();
                senders[a][b] = Some(s);
                receivers[b][a] = Some(r);
            }
        }
        senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (to, from))| ThreadComm {
                rank,
                to: to.into_iter().map(Option::unwrap).collect(),
                from: from.into_iter().map(Option::unwrap).collect(),
            })
            .collect()
    }

    /// Runs `task` on `n` ranks, one thread each, and returns their results by rank.
    pub fn run<R: Send>(n: usize, task: impl Fn(&dyn Comm) -> R + Sync) -> Vec<R> {
        let comms = Self::group(n);
        let task = &task;
        std::thread::scope(|s| {
            let handles: Vec<_> = comms.into_iter().map(|c| s.spawn(move || task(&c))).collect();
            handles.into_iter().map(|h| h.join().expect("a rank panicked")).collect()
        })
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.to.len()
    }

    fn exchange(&self, to: usize, data: &[f64], from: usize) -> Vec<f64> {
        self.to[to].send(data.to_vec()).expect("rank hung up");
        self.from[from].recv().expect("rank hung up")
    }

    fn all_gather(&self, data: &[f64]) -> Vec<Vec<f64>> {
        for s in &self.to {
            s.send(data.to_vec()).expect("rank hung up");
        }
        self.from.iter().map(|r| r.recv().expect("rank hung up")).collect()
    }
}

#[cfg(feature = "mpi")]
pub use self::mpi_comm::MpiComm;

#[cfg(feature = "mpi")]
mod mpi_comm {
    use super::Comm;
    use mpi::datatype::PartitionMut;
    use mpi::topology::SimpleCommunicator;
    use mpi::traits::*;

    /// The ranks of `MPI_COMM_WORLD`. MPI stays initialised while this lives; dropping it
    /// finalises MPI.
    pub struct MpiComm {
        world: SimpleCommunicator,
        _universe: mpi::environment::Universe,
    }

    impl MpiComm {
        /// Initialises MPI (once per process) and returns the world's ranks.
        pub fn init() -> Result<Self, crate::EngineError> {
            let universe = mpi::initialize().ok_or_else(|| {
                crate::EngineError::invalid("mpi", "initialisation", "a process that has not initialised MPI before")
            })?;
            Ok(Self { world: universe.world(), _universe: universe })
        }

        /// Ends every rank of the world with exit code `code` (after an error on this one, which
        /// the others would otherwise wait on for ever).
        pub fn abort(&self, code: i32) -> ! {
            self.world.abort(code)
        }

        /// Whether this process was started by an MPI launcher (`mpirun`, `srun`), from the
        /// environment the launchers set.
        pub fn launched() -> bool {
            ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS"]
                .iter()
                .any(|v| std::env::var_os(v).is_some())
        }
    }

    impl Comm for MpiComm {
        fn rank(&self) -> usize {
            self.world.rank() as usize
        }

        fn size(&self) -> usize {
            self.world.size() as usize
        }

        fn exchange(&self, to: usize, data: &[f64], from: usize) -> Vec<f64> {
            mpi::request::scope(|scope| {
                let sent = self.world.process_at_rank(to as i32).immediate_send(scope, data);
                let (received, _) = self.world.process_at_rank(from as i32).receive_vec::<f64>();
                sent.wait();
                received
            })
        }

        fn all_gather(&self, data: &[f64]) -> Vec<Vec<f64>> {
            let n = self.size();
            let mut counts = vec![0i32; n];
            self.world.all_gather_into(&(data.len() as i32), &mut counts[..]);
            let displs: Vec<i32> = counts
                .iter()
                .scan(0, |acc, &c| {
                    let d = *acc;
                    *acc += c;
                    Some(d)
                })
                .collect();
            let total: i32 = counts.iter().sum();
            let mut buf = vec![0.0f64; total as usize];
            {
                let mut part = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
                self.world.all_gather_varcount_into(data, &mut part);
            }
            (0..n).map(|r| buf[displs[r] as usize..(displs[r] + counts[r]) as usize].to_vec()).collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_exchange_around_a_ring_and_gather_in_rank_order() {
        let out = ThreadComm::run(3, |c| {
            let (r, n) = (c.rank(), c.size());
            let got = c.exchange((r + 1) % n, &[r as f64], (r + n - 1) % n);
            let all = c.all_gather(&vec![r as f64; r + 1]);
            (got, all, c.sum(&[1.0, r as f64]), c.max(r as f64))
        });
        for (r, (got, all, sum, max)) in out.into_iter().enumerate() {
            assert_eq!(got, vec![((r + 2) % 3) as f64]);
            assert_eq!(all, vec![vec![0.0], vec![1.0, 1.0], vec![2.0, 2.0, 2.0]]);
            assert_eq!(sum, vec![3.0, 3.0]);
            assert_eq!(max, 2.0);
        }
    }

    /// The tree sum on every group size up to 9 gives the exact total, the same bits on every
    /// rank, with values whose sum depends on the order of addition.
    #[test]
    fn tree_sums_agree_on_every_rank() {
        for n in 1..=9 {
            let out = ThreadComm::run(n, |c| c.sum(&[c.rank() as f64, 0.1 * (c.rank() as f64 + 1.0).powi(3)]));
            assert_eq!(out[0][0], (n * (n - 1) / 2) as f64, "{n} ranks");
            assert!(out.iter().all(|s| s == &out[0]), "{n} ranks: {out:?}");
        }
    }
}
