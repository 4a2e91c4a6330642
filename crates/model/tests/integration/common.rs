//! Helpers shared by the model's integration tests.

use biofilm_engine::rigid::rotation_matrix;
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::{Role, bond_types, types};
use biofilm_model::config::Config;
use biofilm_model::files::trajectory::INSIDE_DEPTH;
use std::path::PathBuf;

/// A small biofilm that builds and runs in seconds: two bacteria (radius 1.5, cylinder 2, 150
/// shell beads) and eight chains of 20 in a box of 12, τ_G = 0.5, on 2 threads, under
/// velocity Verlet at dt = 0.01 ([`biofilm_model::config::Run::classic`]: the tests of this
/// system were written for it; those of the long step say so).
pub fn small(seed: u64) -> Config {
    let mut c = Config { run: biofilm_model::config::Run::classic(), ..Config::default() };
    c.bx.length = 12.0;
    c.bacteria.count = 2;
    c.bacteria.radius = 1.5;
    c.bacteria.length = 2.0;
    c.bacteria.beads = 150;
    c.polymers.chains = 8;
    c.polymers.length = 20;
    c.crosslinks.tau_g = 0.5;
    c.run.seed = seed;
    c.run.threads = 2;
    c
}

/// A small sweep (two points × two replicas of a box of 10 with one bacterium and four chains,
/// 11 τ0 each, a few seconds a run) for the sweep machinery's tests.
pub const SMALL_SWEEP: &str = r#"
[sweep]
replicas = 2
seed = 3
threads_per_run = 1
[set]
"box.length" = 10.0
"bacteria.count" = 1
"polymers.chains" = 4
"polymers.length" = 20
"run.equilibration" = 1.0
"run.production" = 10.0
"run.thermo_every" = 0.25
"run.trajectory_every" = 5.0
"run.checkpoint_every" = 2.0
"crosslinks.tau_g" = 0.5
"run.integrator" = "velocity-verlet"
"run.dt" = 0.01
"run.bond_substeps" = 1
"run.skin" = 0.3
[grid]
"bacteria.sticky_fraction" = [0.1, 0.6]
"#;

/// An empty scratch path `biofilm-{name}-{pid}` in the temporary directory (anything an
/// earlier run left there is removed; the directory itself is not created).
pub fn fresh(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("biofilm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Checks every crosslink invariant of `MODEL.md` right after an update.
pub fn check_invariants(bio: &Biofilm) -> Result<(), String> {
    let sys = &bio.sim.system();
    let roles = bio.roles();
    let mut held = vec![0u32; sys.particles.len()];
    let (mut n_pp, mut n_pb) = (0, 0);
    for b in sys.bonds.list() {
        if b.kind == bond_types::BACKBONE {
            continue;
        }
        held[b.a as usize] += 1;
        held[b.b as usize] += 1;
        match (roles[b.a as usize], roles[b.b as usize]) {
            (Role::Polymer(c), Role::Polymer(d)) => {
                if c == d {
                    return Err(format!("p–p crosslink ({}, {}) inside chain {c}", b.a, b.b));
                }
                if b.kind != bond_types::CROSSLINK_PP {
                    return Err("p–p crosslink with the p–b bond type".into());
                }
                n_pp += 1;
            }
            (Role::Polymer(_), Role::Sticky(_)) | (Role::Sticky(_), Role::Polymer(_)) => {
                if b.kind != bond_types::CROSSLINK_PB {
                    return Err("p–b crosslink with the p–p bond type".into());
                }
                n_pb += 1;
            }
            other => return Err(format!("crosslink between non-linkers {other:?}")),
        }
        let p = &sys.particles;
        let (i, j) = (p.index_of(b.a), p.index_of(b.b));
        let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if l > bio.config.crosslinks.r_break {
            return Err(format!("crosslink ({}, {}) of length {l} survived the update", b.a, b.b));
        }
    }
    if let Some(t) = held.iter().position(|&h| h > 1) {
        return Err(format!("linker {t} holds {} crosslinks", held[t]));
    }
    if bio.counts() != (n_pp, n_pb) {
        return Err(format!("the model counts {:?} crosslinks, the bonds ({n_pp}, {n_pb})", bio.counts()));
    }
    let bound = bio.config.polymers.chains * bio.config.polymers.length;
    if n_pp + n_pb > bound {
        return Err(format!("{} crosslinks exceed N_p·B_p = {bound}", n_pp + n_pb));
    }
    Ok(())
}

/// Current axis (long, smallest-inertia principal axis) of each bacterium.
fn axes(bio: &Biofilm) -> Vec<([f64; 3], [f64; 3])> {
    bio.sim
        .system()
        .bodies
        .iter()
        .map(|b| {
            let k = (0..3).min_by(|&x, &y| b.inertia[x].total_cmp(&b.inertia[y])).unwrap();
            let m = rotation_matrix(b.quat);
            (b.com, [m[0][k], m[1][k], m[2][k]])
        })
        .collect()
}

/// The solvent and polymer beads inside a bacterium (deeper than [`INSIDE_DEPTH`] below the
/// shell surface): (tag, type, distance from the axis) each; and the number of beads checked.
pub fn beads_inside_the_bacteria(bio: &Biofilm) -> (Vec<(u32, u16, f64)>, usize) {
    let b = &bio.config.bacteria;
    let (rad, h) = (b.radius, 0.5 * b.length);
    let sys = &bio.sim.system();
    let p = &sys.particles;
    let (mut inside, mut checked) = (Vec::new(), 0);
    for (com, u) in axes(bio) {
        for i in 0..p.len() {
            if p.kind[i] != types::SOLVENT && p.kind[i] != types::POLYMER {
                continue;
            }
            let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - com[k]));
            let t = (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]).clamp(-h, h);
            let e: f64 = (0..3).map(|k| (d[k] - t * u[k]).powi(2)).sum::<f64>().sqrt();
            if e <= rad - INSIDE_DEPTH {
                inside.push((p.tag[i], p.kind[i], e));
            }
            checked += 1;
        }
    }
    (inside, checked)
}

/// Checks that no solvent or polymer bead is inside a bacterium; the number of beads checked.
pub fn no_bead_inside_the_bacteria(bio: &Biofilm) -> Result<usize, String> {
    let (inside, checked) = beads_inside_the_bacteria(bio);
    match inside.first() {
        None => Ok(checked),
        Some(&(tag, kind, e)) => Err(format!(
            "{} bead {tag} at {e:.3} from the axis of a bacterium of radius {}",
            ["solvent", "polymer"][kind as usize],
            bio.config.bacteria.radius
        )),
    }
}
