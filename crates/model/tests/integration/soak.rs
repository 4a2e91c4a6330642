//! Soak: the default biofilm run long with its kinetics, its invariants checked after every
//! kinetics window — no NaN, total momentum conserved, no solvent or polymer inside a shell,
//! every crosslink between linkers of the right kinds, each linker holding at most one, none
//! longer than R_max after an update, new ones formed within [r_min, r_max], the backbone
//! unchanged and the crosslink count equal to the events' running balance — and the mean
//! reported temperature at kBT. `soak_default_biofilm_briefly` runs 2 000 steps (80 τ0) in the suite;
//! `soak_default_biofilm` (ignored) runs 10^6 (`BIOFILM_SOAK_STEPS` changes that):
//! `cargo test --release -p biofilm-model --test integration soak:: -- --ignored --nocapture`.
//! The bacteria have their excluded-volume core (`bacteria.core = "wall"`, the default), so no
//! bead may be inside one at any check. `BIOFILM_SOAK_COUNT_LEAKS=1` counts the beads inside the
//! bacteria instead of stopping at the first, to check every other invariant over the whole run
//! and measure a leak; `BIOFILM_SOAK_CORE=none` runs the bare bead shells, which leak (about one
//! bead per 1000 τ0 into the four bacteria), so that the comparison stays reproducible.

use crate::common;

use anyhow::{Result, bail};
use biofilm_analysis::stats::estimate_from;
use biofilm_engine::thermo::total_momentum;
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::{self, bond_types};
use biofilm_model::config::Config;
use biofilm_model::kinetics::EventKind;
use biofilm_model::operations::CrosslinkUpdater;
use biofilm_model::run_loop::{Operation, RunLoop, RunState, StepBudget, Trigger};

/// What the soak saw.
#[derive(Default)]
struct Record {
    temperatures: Vec<f64>,
    largest_momentum: f64,
    /// Beads inside the bacteria at each check, when counted rather than refused.
    inside: Vec<(u64, usize)>,
}

/// Checks the invariants after every kinetics window and records the temperature.
struct Invariants<'r> {
    trigger: Trigger,
    backbone: usize,
    balance: i64,
    momentum_scale: f64,
    count_leaks: bool,
    record: &'r mut Record,
}

impl Operation for Invariants<'_> {
    fn name(&self) -> &'static str {
        "invariants"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        let k = state.step();
        let bio = &state.bio;
        let sys = &bio.sim.system();
        let p = &sys.particles;
        if let Some(i) = (0..p.len()).find(|&i| p.pos[i].iter().chain(&p.vel[i]).any(|x| !x.is_finite())) {
            bail!("step {k}: particle {} has position {:?}, velocity {:?}", p.tag[i], p.pos[i], p.vel[i]);
        }
        let m = total_momentum(sys);
        let size = m.iter().map(|x| x * x).sum::<f64>().sqrt();
        self.record.largest_momentum = self.record.largest_momentum.max(size);
        if size > self.momentum_scale {
            bail!("step {k}: total momentum {m:?}, above {:e}", self.momentum_scale);
        }
        if self.count_leaks {
            self.record.inside.push((k, common::beads_inside_the_bacteria(bio).0.len()));
        } else {
            common::no_bead_inside_the_bacteria(bio).map_err(|e| anyhow::anyhow!("step {k}: {e}"))?;
        }
        common::check_invariants(bio).map_err(|e| anyhow::anyhow!("step {k}: {e}"))?;
        let backbone = sys.bonds.list().iter().filter(|b| b.kind == bond_types::BACKBONE).count();
        if backbone != self.backbone {
            bail!("step {k}: {backbone} backbone bonds, built with {}", self.backbone);
        }
        let x = &bio.config.crosslinks;
        for (_, e) in &state.events {
            match e.kind {
                EventKind::Create => {
                    if !(x.r_min..=x.r_max).contains(&e.length) {
                        bail!("step {k}: crosslink ({}, {}) formed at length {}", e.a, e.b, e.length);
                    }
                    self.balance += 1;
                }
                EventKind::Break | EventKind::Forced => self.balance -= 1,
            }
        }
        let (n_pp, n_pb) = bio.counts();
        if (n_pp + n_pb) as i64 != self.balance {
            bail!("step {k}: {} crosslinks, but the events leave {}", n_pp + n_pb, self.balance);
        }
        // The temperature the run reports (the half-step velocities' under the midpoint sweep).
        self.record.temperatures.push(bio.sim.thermo().temperature);
        if k.is_multiple_of(100_000) {
            let inside = self.record.inside.last().map_or(0, |x| x.1);
            eprintln!(
                "step {k}: invariants hold; N_pp {n_pp}, N_pb {n_pb}, |P| {size:e}, beads inside the bacteria {inside}"
            );
        }
        Ok(())
    }
}

/// Runs the default biofilm for `steps` steps with the invariants checked after every window;
/// returns the temperatures seen and the largest total momentum.
fn soak(steps: u64) -> (Vec<f64>, f64, usize) {
    let mut config = Config::default();
    if let Ok(core) = std::env::var("BIOFILM_SOAK_CORE") {
        config.bacteria.core = biofilm_model::files::variant_from_name(&core).expect("BIOFILM_SOAK_CORE: wall or none");
    }
    let built = builder::build(&config).unwrap();
    let beads = built.report.n_beads;
    let backbone = config.polymers.chains * (config.polymers.length - 1);
    let bio = Biofilm::new(&config, built).unwrap();
    let m0 = total_momentum(&bio.sim.system()).iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut record = Record::default();
    let invariants = Invariants {
        trigger: CrosslinkUpdater::schedule(&config).unwrap(),
        backbone,
        balance: 0,
        // Round-off in the sums of N forces a step, growing as a random walk: far above it,
        // far below the momentum of a single bead (~1).
        momentum_scale: 1e-9 * beads as f64 + m0,
        count_leaks: std::env::var_os("BIOFILM_SOAK_COUNT_LEAKS").is_some(),
        record: &mut record,
    };
    let mut run = RunLoop::new(RunState::new(bio)).with(CrosslinkUpdater::new(&config).unwrap()).with(invariants);
    run.run(steps, &mut StepBudget::unlimited()).unwrap();
    let (n_pp, n_pb) = run.into_state().bio.counts();
    assert!(n_pp + n_pb > 0, "no crosslink formed");
    (record.temperatures, record.largest_momentum, beads)
}

/// The mean of the temperatures after the first `skip` is kBT: within four standard errors
/// (autocorrelation-corrected) plus 0.01 for the integrator's time-step error (velocity-Verlet
/// DPD's excess at dt = 0.01 is 0.0043 for the pure fluid, see the engine's dpd_fluid test;
/// the midpoint sweep's half-step temperature is 0.5 % low at dt = 0.04, README "Time step and
/// integrator").
fn assert_temperature(t: &[f64], skip: usize) {
    let e = estimate_from(t, skip);
    eprintln!("⟨T⟩ = {:.4} ± {:.4} over {} windows", e.mean, e.stderr, t.len() - skip);
    assert!((e.mean - 1.0).abs() < 4.0 * e.stderr + 0.01, "⟨T⟩ = {} ± {}", e.mean, e.stderr);
}

#[test]
fn soak_default_biofilm_briefly() {
    let (t, p, beads) = soak(2_000);
    eprintln!("{beads} beads, largest |P| {p:e}");
    // 2 000 steps of the default dt = 0.04 are 80 τ0: 40 windows of τ_G = 2.
    assert_eq!(t.len(), 40);
    assert_temperature(&t, 0);
}

#[test]
#[ignore = "10^6 steps of the default biofilm: hours on 2 cores"]
fn soak_default_biofilm() {
    let steps = std::env::var("BIOFILM_SOAK_STEPS").map_or(1_000_000, |s| s.parse().expect("BIOFILM_SOAK_STEPS"));
    let (t, p, beads) = soak(steps);
    eprintln!("{beads} beads, {steps} steps, largest |P| {p:e}");
    assert_temperature(&t, t.len() / 10);
}
