//! The bonds against the time step: the crosslink-length distribution, N_pp and N_pb of the
//! default biofilm at K_CL = 300, and the backbone-length distribution, for the integrators at
//! several dt, with and without bond substeps. A measurement for issue 13, not a check:
//! `cargo test --release -p biofilm-model --test integration dt_bonds:: -- --ignored --nocapture`
//! (`DT_BONDS_SUBSTEPS_ONLY=1`: only the rows with substeps; `DT_BONDS_MIDPOINT_ONLY=1`: only
//! those of `shardlow-midpoint`).
//!
//! Velocity Verlet samples a harmonic bond of angular frequency ω with a variance too large by
//! 1/(1 − (ω dt/2)²) (its shadow Hamiltonian), and a K_CL = 300 crosslink between two beads
//! (U = K (l − l0)², ω = √(2·2K/m) = 34.6/τ0) has ω dt = 0.35 at dt = 0.01: +3 %, +14 % at
//! 0.02. This measures what the model sees.

use biofilm_engine::Integrator;
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::{self, bond_types};
use biofilm_model::config::Config;

/// Mean and standard error of the mean of `x` from `blocks` consecutive blocks.
fn block(x: &[f64], blocks: usize) -> (f64, f64) {
    let n = x.len() / blocks;
    let means: Vec<f64> = (0..blocks).map(|b| x[b * n..(b + 1) * n].iter().sum::<f64>() / n as f64).collect();
    let m = means.iter().sum::<f64>() / blocks as f64;
    let v = means.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (blocks - 1) as f64;
    (m, (v / blocks as f64).sqrt())
}

struct Row {
    mean_pp: (f64, f64),
    sd_pp: (f64, f64),
    sd_backbone: (f64, f64),
    n_pp: (f64, f64),
    n_pb: (f64, f64),
}

fn measure(integrator: Integrator, dt: f64, substeps: u32, time: f64) -> Row {
    let mut c = Config { run: biofilm_model::config::Run::classic(), ..Config::default() };
    c.crosslinks.k = 300.0;
    c.run.dt = dt;
    c.run.integrator = integrator;
    c.run.bond_substeps = substeps;
    c.run.threads = 2;
    c.run.seed = 77;
    let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    let window = (c.crosslinks.tau_g / dt).round() as u64;
    let windows = (time / c.crosslinks.tau_g).round() as usize;
    // Per window: the mean and the mean square deviation from l0 of the p–p crosslinks and of
    // the backbone bonds, and the counts.
    let (mut m_pp, mut s_pp, mut s_bb, mut n_pp, mut n_pb) = (vec![], vec![], vec![], vec![], vec![]);
    let l0 = c.crosslinks.l0;
    for w in 0..windows {
        bio.sim.run(window).unwrap();
        bio.update_crosslinks();
        if w < windows / 4 {
            continue;
        }
        let pp: Vec<f64> = bio
            .links()
            .iter()
            .filter(|l| l.channel == biofilm_model::kinetics::Channel::PolymerPolymer)
            .map(|l| l.length)
            .collect();
        if !pp.is_empty() {
            m_pp.push(pp.iter().sum::<f64>() / pp.len() as f64);
            s_pp.push(pp.iter().map(|l| (l - l0).powi(2)).sum::<f64>() / pp.len() as f64);
        }
        let p = &bio.sim.system().particles;
        let bx = &bio.sim.system().bx;
        let bb: Vec<f64> = bio
            .sim
            .system()
            .bonds
            .list()
            .iter()
            .filter(|b| b.kind == bond_types::BACKBONE)
            .map(|b| {
                let (i, j) = (p.index_of(b.a), p.index_of(b.b));
                let d = bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .collect();
        let l0b = c.polymers.bond_l0;
        s_bb.push(bb.iter().map(|l| (l - l0b).powi(2)).sum::<f64>() / bb.len() as f64);
        let (a, b) = bio.counts();
        n_pp.push(a as f64);
        n_pb.push(b as f64);
    }
    let sqrt = |(m, e): (f64, f64)| (m.sqrt(), 0.5 * e / m.sqrt());
    Row {
        mean_pp: block(&m_pp, 10),
        sd_pp: sqrt(block(&s_pp, 10)),
        sd_backbone: sqrt(block(&s_bb, 10)),
        n_pp: block(&n_pp, 10),
        n_pb: block(&n_pb, 10),
    }
}

#[test]
#[ignore]
fn bonds_against_dt() {
    let time: f64 = std::env::var("DT_BONDS_TIME").ok().and_then(|v| v.parse().ok()).unwrap_or(200.0);
    println!("K_CL = 300, default biofilm, {time} τ0 per point (last three quarters measured)");
    println!("| integrator | dt | bond substeps | ⟨l⟩ p–p | rms(l − l0) p–p | rms(l − l0) backbone | N_pp | N_pb |");
    println!("|---|---|---|---|---|---|---|---|");
    let only_substeps = std::env::var("DT_BONDS_SUBSTEPS_ONLY").is_ok();
    let only_midpoint = std::env::var("DT_BONDS_MIDPOINT_ONLY").is_ok();
    let steps = [(0.005, 1), (0.01, 1), (0.02, 1), (0.02, 4)];
    let mut rows: Vec<(Integrator, &str, f64, u32)> = Vec::new();
    for (integrator, name) in [(Integrator::VelocityVerlet, "velocity-verlet"), (Integrator::Shardlow, "shardlow")] {
        rows.extend(steps.iter().map(|&(dt, n)| (integrator, name, dt, n)));
    }
    for (dt, n) in [(0.02, 4), (0.04, 8)] {
        rows.push((Integrator::ShardlowMidpoint, "shardlow-midpoint", dt, n));
    }
    for (integrator, name, dt, substeps) in rows {
        if (only_substeps && substeps == 1) || (only_midpoint && integrator != Integrator::ShardlowMidpoint) {
            continue;
        }
        let r = measure(integrator, dt, substeps, time);
        let f = |(m, e): (f64, f64), p: usize| format!("{m:.p$} ± {e:.p$}");
        println!(
            "| {name} | {dt} | {substeps} | {} | {} | {} | {} | {} |",
            f(r.mean_pp, 4),
            f(r.sd_pp, 4),
            f(r.sd_backbone, 4),
            f(r.n_pp, 1),
            f(r.n_pb, 1)
        );
    }
}
