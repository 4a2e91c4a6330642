//! The reference DPD fluid (ρ = 3, A = 25, γ = 4.5, kBT = 1, rc = 1, N = 3000 in a box of edge
//! 10) against LAMMPS: ⟨T⟩, ⟨P⟩ and ⟨U/N⟩ must agree within four combined standard errors at
//! dt = 0.02 and 0.01, and the O(dt) temperature excess of velocity-Verlet DPD must shrink with
//! dt. (At dt = 0.04 we measured T = 1.0291 ± 0.0004 against LAMMPS's 1.0272 ± 0.0005: our θ is
//! uniform, LAMMPS's Gaussian, which differ at O(dt²); P and U/N agreed within 2σ there.)
//!
//! LAMMPS references: LAMMPS 22 Jul 2025 Update 4 (PyPI `lammps[mpi]==2025.7.22.4.0`), serial,
//! input `bench/lammps-ref/in.thermo` (= `bench/lammps/in.solvent` with thermo every
//! 10 steps), run by `bench/lammps-ref/measure.py`: 2000 equilibration steps, then 1000 τ0 of
//! production, mean ± standard error from 20 blocks. Full tables: `bench/lammps-ref/results.md`.
//! LAMMPS `temp` uses 3N − 3 degrees of freedom, as we do; its `press` includes the
//! conservative, dissipative and random pair virial, as our total does.

use crate::common;

use biofilm_engine::{Settings, Simulation};

struct Reference {
    dt: f64,
    t: (f64, f64),
    p: (f64, f64),
    pe: (f64, f64),
}

const LAMMPS_DT_002: Reference =
    Reference { dt: 0.02, t: (1.01027, 0.00056), p: (23.7349, 0.0032), pe: (4.55316, 0.00026) };
const LAMMPS_DT_001: Reference =
    Reference { dt: 0.01, t: (1.00434, 0.00070), p: (23.6940, 0.0031), pe: (4.54704, 0.00053) };

/// (⟨T⟩, ⟨P⟩, ⟨U/N⟩), each with its standard error, over `time` τ0 after 20 τ0 of
/// equilibration (the first 2 τ0 at dt = 0.01, which lets the overlaps of the random start relax
/// without any particle crossing the skin in one step).
fn measure(dt: f64, time: f64, seed: u64) -> [(f64, f64); 3] {
    let mut start = common::solvent(10.0, 0.01, 2, seed);
    start.run(200).unwrap();
    let settings = Settings { dt, ..start.settings().clone() };
    let (sys, dpd, step) = start.into_parts();
    let mut sim = Simulation::new_at(sys, dpd, settings, step).unwrap();
    sim.run((18.0 / dt) as u64).unwrap();
    let n = sim.system.particles.len() as f64;
    let (mut t, mut p, mut pe) = (Vec::new(), Vec::new(), Vec::new());
    let samples = (time / dt / 10.0) as usize;
    for _ in 0..samples {
        sim.run(10).unwrap();
        let th = sim.thermo();
        t.push(th.temperature);
        p.push(th.pressure());
        pe.push(th.potential_energy() / n);
    }
    [common::block_mean_err(&t, 20), common::block_mean_err(&p, 20), common::block_mean_err(&pe, 20)]
}

fn compare(name: &str, ours: (f64, f64), theirs: (f64, f64)) {
    let sigma = (ours.1 * ours.1 + theirs.1 * theirs.1).sqrt();
    eprintln!(
        "{name}: ours {:.5} ± {:.5}, LAMMPS {:.5} ± {:.5} ({:+.1} σ)",
        ours.0,
        ours.1,
        theirs.0,
        theirs.1,
        (ours.0 - theirs.0) / sigma
    );
    assert!((ours.0 - theirs.0).abs() < 4.0 * sigma, "{name}: ours {ours:?}, LAMMPS {theirs:?}");
}

fn check(reference: &Reference, time: f64, seed: u64) -> f64 {
    let [t, p, pe] = measure(reference.dt, time, seed);
    compare(&format!("T (dt = {})", reference.dt), t, reference.t);
    compare(&format!("P (dt = {})", reference.dt), p, reference.p);
    compare(&format!("U/N (dt = {})", reference.dt), pe, reference.pe);
    t.0
}

#[test]
fn temperature_and_pressure_match_lammps_and_the_dt_bias_shrinks() {
    let t_coarse = check(&LAMMPS_DT_002, 500.0, 41);
    let t_fine = check(&LAMMPS_DT_001, 500.0, 43);
    // The excess grows about linearly with dt (LAMMPS: 0.0103 at dt = 0.02, 0.0043 at 0.01).
    assert!(
        t_coarse - 1.0 > 1.5 * (t_fine - 1.0).abs(),
        "T − 1: {} at dt 0.02, {} at dt 0.01",
        t_coarse - 1.0,
        t_fine - 1.0
    );
}
