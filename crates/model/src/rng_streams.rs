//! Every random stream of the model, with its salt: one list, so that no two streams can share
//! a seed by accident and a reader sees at once where randomness enters. Each stream's seed is
//! the run's `run.seed` mixed with the stream's salt (and, for per-window streams, the window).
//! The engine salts its own two streams from `run.seed`: the initial Maxwell–Boltzmann
//! velocities (`System::thermalize`) and the pair noise (Philox keyed by seed, step and tags).

/// Salt of the builder's placement of bacteria, chains and sticky beads ("builder").
const BUILD: u64 = 0x0062_7569_6c64_6572;
/// Salt of the crosslink kinetics ("kinetics"); each window also mixes in its index.
const KINETICS: u64 = 0x6b69_6e65_7469_6373;

/// Salt of the pair noise while settling ("settle"), so that the run proper does not replay it.
const SETTLE: u64 = 0x0000_7365_7474_6c65;

/// Seed of the pair noise of the settling before a fresh run of `seed`.
pub fn settle(seed: u64) -> u64 {
    seed ^ SETTLE
}

/// Seed of the builder's generator for `seed`.
pub fn build(seed: u64) -> u64 {
    seed ^ BUILD
}

/// Seed of kinetics window number `window` for `seed`.
pub fn kinetics_window(seed: u64, window: u64) -> u64 {
    seed ^ window.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ KINETICS
}

/// Seed of replica `replica` of a rheology measurement whose configuration has `seed`.
pub fn rheology_replica(seed: u64, replica: usize) -> u64 {
    seed.wrapping_add(replica as u64)
}

/// Seed of replica `replica` of sweep point `point` under the sweep's master seed: SplitMix64 of
/// the three, so runs are independent across points and replicas and the same on every machine.
pub fn sweep_replica(master: u64, point: usize, replica: usize) -> u64 {
    let mut z = master;
    for v in [point as u64, replica as u64] {
        z = splitmix64(z ^ splitmix64(v.wrapping_add(0x9E37_79B9_7F4A_7C15)));
    }
    z >> 1 // keep it a positive TOML integer
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
