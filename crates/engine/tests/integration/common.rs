//! Helpers shared by the engine's integration tests.

pub use biofilm_analysis::stats::block_mean_err;
use biofilm_engine::setup::FluidSpec;
pub use biofilm_engine::setup::{add_shells, bond_to_nearest_free};
use biofilm_engine::thermo::total_momentum;
use biofilm_engine::{DpdForce, Particles, Settings, Simulation, SimulationState, System};

/// The reference solvent (ρ = 3, A = 25, γ = 4.5) in a cubic box of edge `l`.
pub fn solvent(l: f64, dt: f64, threads: usize, seed: u64) -> Simulation {
    let (sys, dpd) = FluidSpec::solvent(l, seed).build().unwrap();
    Simulation::new(sys, dpd, Settings { dt, threads, seed, ..Settings::default() }).unwrap()
}

/// A polymer solution (10 % of beads in chains of 100, bonded pairs excluded) of edge `l` with
/// two rigid shells, for tests that need every kind of interaction at once.
pub fn everything(l: f64, threads: usize, seed: u64) -> Simulation {
    let (mut sys, dpd) = mixed_system(l, seed);
    sys.thermalize(1.0, seed);
    Simulation::new(sys, dpd, Settings { dt: 0.01, threads, seed, bonded_pairs_interact: false, ..Settings::default() })
        .unwrap()
}

/// The system of [`everything`], before thermalisation.
pub fn mixed_system(l: f64, seed: u64) -> (System, DpdForce) {
    let (mut sys, dpd) = FluidSpec::polymer(l, seed).build().unwrap();
    add_shells(&mut sys, &[[0.25 * l, 0.25 * l, 0.3 * l], [0.7 * l, 0.6 * l, 0.75 * l]], 1.0, 1.0, 60, 1).unwrap();
    (sys, dpd)
}

/// The reference solvent of edge `l` under steady Lees–Edwards shear at rate `rate`, its
/// velocities started on the streaming profile γ̇ (z − L/2) so that no start-up flow has to
/// develop (momentum takes L²ρ/η ≈ 200 τ0 to diffuse across a box of 8).
pub fn sheared_solvent(l: f64, rate: f64, threads: usize, seed: u64) -> Simulation {
    let (mut sys, dpd) = FluidSpec::solvent(l, seed).build().unwrap();
    start_on_profile(&mut sys, rate);
    let shear = biofilm_engine::simulation::Shear::Steady { rate, start: 0.0 };
    Simulation::new(sys, dpd, Settings { dt: 0.01, threads, seed, shear, ..Settings::default() }).unwrap()
}

/// Adds the streaming profile γ̇ (z − Lz/2) of shear rate `rate` to the x velocities.
pub fn start_on_profile(sys: &mut System, rate: f64) {
    let lz = sys.bx.lengths()[2];
    let p = &mut sys.particles;
    for i in 0..p.len() {
        p.vel[i][0] += rate * (p.pos[i][2] - 0.5 * lz);
    }
}

/// Positions and velocities by tag, as bits: equal only for the same trajectory to the last bit.
pub fn snapshot(sim: &Simulation) -> Vec<[u64; 6]> {
    let p = &sim.system.particles;
    let mut out = vec![[0u64; 6]; p.len()];
    for i in 0..p.len() {
        let (r, v) = (p.pos[i], p.vel[i]);
        out[p.tag[i] as usize] = [r[0], r[1], r[2], v[0], v[1], v[2]].map(f64::to_bits);
    }
    out
}

/// What [`conserves_reproduces_resumes`] leaves for a test's own checks: the one-thread run's
/// state and snapshot after its first steps, its pair force and settings.
pub struct Checked {
    pub state: SimulationState,
    pub snapshot: Vec<[u64; 6]>,
    pub dpd: DpdForce,
    pub settings: Settings,
}

/// Runs `make(1)` for `steps` steps and asserts that the total momentum moved by no more than
/// round-off (1e-16 per particle and velocity update, accumulating as a random walk, times 100,
/// with `updates` velocity updates per particle and step), that `make(2)` takes the same
/// trajectory bit for bit, and that the state taken then continues bit for bit over `more`
/// steps.
pub fn conserves_reproduces_resumes(
    make: impl Fn(usize) -> Simulation,
    steps: u64,
    more: u64,
    updates: f64,
) -> Checked {
    let mut a = make(1);
    let p0 = total_momentum(&a.system);
    let n = a.system.particles.len() as f64;
    a.run(steps).unwrap();
    let p = total_momentum(&a.system);
    for k in 0..3 {
        let bound = 1e-16 * (n * steps as f64 * updates).sqrt() * 100.0;
        assert!((p[k] - p0[k]).abs() < bound, "momentum drifted from {p0:?} to {p:?} (bound {bound:e})");
    }
    let mut b = make(2);
    b.run(steps).unwrap();
    let snap = snapshot(&a);
    assert_eq!(snap, snapshot(&b), "trajectories differ between 1 and 2 threads");
    let state = a.state();
    let (dpd, settings) = (a.dpd().clone(), a.settings().clone());
    let mut resumed = Simulation::from_state(state.clone(), dpd.clone(), settings.clone()).unwrap();
    a.run(more).unwrap();
    resumed.run(more).unwrap();
    assert_eq!(snapshot(&a), snapshot(&resumed), "the resumed run differs");
    Checked { state, snapshot: snap, dpd, settings }
}

/// The largest position (unwrapped in `sys`'s box) and velocity differences, by tag, between
/// two copies of a system's particles.
pub fn largest_difference(sys: &System, a: &Particles, b: &Particles) -> (f64, f64) {
    let (mut dr, mut dv) = (0.0f64, 0.0f64);
    for t in 0..a.len() as u32 {
        let (i, j) = (a.index_of(t), b.index_of(t));
        let (ra, rb) = (sys.bx.unwrap(a.pos[i], a.image[i]), sys.bx.unwrap(b.pos[j], b.image[j]));
        for k in 0..3 {
            dr = dr.max((ra[k] - rb[k]).abs());
            dv = dv.max((a.vel[i][k] - b.vel[j][k]).abs());
        }
    }
    (dr, dv)
}

/// The largest position and velocity differences by tag in the sheared box `bx`: positions as
/// minimum images (the two runs wrap at different times, each across the sheared boundary at
/// its own offset), velocities corrected by the velocity jump of that image.
pub fn sheared_difference(bx: &biofilm_engine::PeriodicBox, a: &Particles, b: &Particles) -> (f64, f64) {
    let (mut dr, mut dv) = (0.0f64, 0.0f64);
    for t in 0..a.len() as u32 {
        let (i, j) = (a.index_of(t), b.index_of(t));
        let (d, nz) = bx.minimum_image_with_count(std::array::from_fn(|k| a.pos[i][k] - b.pos[j][k]));
        let mut w: [f64; 3] = std::array::from_fn(|k| a.vel[i][k] - b.vel[j][k]);
        w[0] -= nz * bx.shear_velocity();
        for k in 0..3 {
            dr = dr.max(d[k].abs());
            dv = dv.max(w[k].abs());
        }
    }
    (dr, dv)
}
