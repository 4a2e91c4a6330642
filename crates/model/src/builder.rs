//! Builds the biofilm of a [`Config`]: bacteria placed without overlap, sticky beads, EPS
//! chains that avoid the bacteria, and solvent outside the bacteria only.

use crate::config::{Config, CoreKind};
use biofilm_engine::setup::spherocylinder_shell;
use biofilm_engine::{BondType, Core, DpdForce, EngineError, ParticleType, PeriodicBox, System};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::f64::consts::PI;
use thiserror::Error;

/// Type indices of the four bead types.
pub mod types {
    /// Solvent.
    pub const SOLVENT: u16 = 0;
    /// EPS polymer.
    pub const POLYMER: u16 = 1;
    /// Bacterial shell, not sticky.
    pub const BACTERIUM: u16 = 2;
    /// Bacterial shell, sticky (same pair coefficients as `BACTERIUM`).
    pub const STICKY: u16 = 3;
}

/// Bond type indices.
pub mod bond_types {
    /// Polymer backbone.
    pub const BACKBONE: u16 = 0;
    /// Polymer–polymer crosslink.
    pub const CROSSLINK_PP: u16 = 1;
    /// Polymer–bacterium crosslink.
    pub const CROSSLINK_PB: u16 = 2;
    /// Names, in index order.
    pub const NAMES: [&str; 3] = ["backbone", "crosslink_pp", "crosslink_pb"];
}

/// What a bead can do in the crosslink kinetics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Role {
    /// Solvent or non-sticky shell bead: never crosslinks.
    Inert,
    /// Polymer bead of chain `chain`: a linker.
    Polymer(u32),
    /// Sticky bead of bacterium `body`: a linker for p–b crosslinks only.
    Sticky(u32),
}

/// A bacterium's placement.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Placement {
    /// Centre.
    pub centre: [f64; 3],
    /// Unit axis.
    pub axis: [f64; 3],
}

/// Thickness of the shell layer kept free of solvent at the start (rc): half a bead spacing
/// plus a margin.
pub const SHELL_LAYER: f64 = 0.3;

/// Counts and volume fractions of a built system.
#[derive(Clone, Debug, Serialize)]
pub struct BuildReport {
    /// All beads.
    pub n_beads: usize,
    /// Solvent beads.
    pub n_solvent: usize,
    /// Polymer beads.
    pub n_polymer: usize,
    /// Shell beads.
    pub n_shell: usize,
    /// Sticky shell beads.
    pub n_sticky: usize,
    /// Volume fraction of the bacteria (radius R plus the shell layer).
    pub bacteria_volume_fraction: f64,
    /// Number density of beads outside the bacteria.
    pub density_outside: f64,
}

/// The built model: system, pair force, roles of the beads, and the bacteria's placements.
pub struct Built {
    /// The engine system.
    pub system: System,
    /// Pair coefficients.
    pub dpd: DpdForce,
    /// Role of each tag.
    pub roles: Vec<Role>,
    /// Where the bacteria are.
    pub bacteria: Vec<Placement>,
    /// Counts.
    pub report: BuildReport,
}

/// Why a build failed.
#[derive(Debug, Error)]
pub enum BuildError {
    /// The engine refused something.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// The bacteria or chains did not fit.
    #[error("{0}")]
    DoesNotFit(String),
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Distance from point `d` (relative to the segment's centre) to a segment of half length `h`
/// along unit `u`.
pub(crate) fn point_segment(d: [f64; 3], u: [f64; 3], h: f64) -> f64 {
    let t = dot(d, u).clamp(-h, h);
    let e = [d[0] - t * u[0], d[1] - t * u[1], d[2] - t * u[2]];
    dot(e, e).sqrt()
}

/// Shortest distance between two segments (centres 0 and `d`, unit axes u, v, half length h),
/// by sampling one and projecting on the other (accurate to a few per cent of h, enough for
/// an overlap test with clearance).
fn segment_segment(d: [f64; 3], u: [f64; 3], v: [f64; 3], h: f64) -> f64 {
    (0..=32)
        .map(|k| {
            let s = -h + 2.0 * h * k as f64 / 32.0;
            let p = [d[0] + s * v[0], d[1] + s * v[1], d[2] + s * v[2]];
            point_segment(p, u, h)
        })
        .fold(f64::INFINITY, f64::min)
}

fn random_unit(rng: &mut Xoshiro256PlusPlus) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..2.0 * PI);
    let s = (1.0 - z * z).sqrt();
    [s * phi.cos(), s * phi.sin(), z]
}

/// Rotation matrix taking the z axis to `a` (Rodrigues).
fn rotation_to(a: [f64; 3]) -> [[f64; 3]; 3] {
    let c = a[2];
    let (kx, ky) = (-a[1], a[0]);
    let s = (kx * kx + ky * ky).sqrt();
    if s < 1e-12 {
        let sign = if c > 0.0 { 1.0 } else { -1.0 };
        return [[1.0, 0.0, 0.0], [0.0, sign, 0.0], [0.0, 0.0, sign]];
    }
    let (kx, ky) = (kx / s, ky / s);
    let k = [kx, ky, 0.0];
    let mut m = [[0.0; 3]; 3];
    let kk = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            let id = if i == j { 1.0 } else { 0.0 };
            let k2: f64 = (0..3).map(|l| kk[i][l] * kk[l][j]).sum();
            m[i][j] = id + s * kk[i][j] + (1.0 - c) * k2;
        }
    }
    m
}

/// The DPD pair force of `config`'s four bead types; with `shell_repulsion`, the repulsion
/// between the shells and the solvent and polymer beads replaced by it (the settling of
/// [`crate::biofilm::Biofilm::new`]).
pub fn pair_force(config: &Config, shell_repulsion: Option<f64>) -> Result<DpdForce, EngineError> {
    let i = &config.interactions;
    let mut dpd = DpdForce::new(4, 1.0, 1.0)?;
    let species = |t: usize| [0, 1, 2, 2][t];
    let (a_sb, a_pb) = shell_repulsion.map_or((i.a_sb, i.a_pb), |a| (a, a));
    let a = [[i.a_ss, i.a_sp, a_sb], [i.a_sp, i.a_pp, a_pb], [a_sb, a_pb, i.a_bb]];
    for p in 0..4 {
        for q in p..4 {
            dpd.set_pair(p, q, a[species(p)][species(q)], i.gamma)?;
        }
    }
    Ok(dpd)
}

/// How many beads of each kind the system of a [`Config`] has: known before it is built (the
/// builder places exactly these or fails), so that its size can be checked first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeadCounts {
    /// Shell beads of all bacteria.
    pub shell: usize,
    /// Polymer beads of all chains.
    pub polymer: usize,
    /// Solvent beads: density ρ in the volume outside the bacteria, less the polymer beads.
    pub solvent: usize,
    /// Volume the bacteria exclude from the solvent: radius R plus [`SHELL_LAYER`] (rc³).
    pub bacteria_volume: f64,
}

impl BeadCounts {
    /// The counts of `config`'s system.
    pub fn of(config: &Config) -> Self {
        let (b, p) = (&config.bacteria, &config.polymers);
        let rad = b.radius + SHELL_LAYER;
        let bacteria_volume = b.count as f64 * (PI * rad * rad * b.length + 4.0 / 3.0 * PI * rad.powi(3));
        let v_out = config.bx.length.powi(3) - bacteria_volume;
        let polymer = p.chains * p.length;
        let solvent = ((config.bx.density * v_out).round() as usize).saturating_sub(polymer);
        Self { shell: b.count * b.beads, polymer, solvent, bacteria_volume }
    }

    /// All beads.
    pub fn total(&self) -> usize {
        self.shell + self.polymer + self.solvent
    }
}

/// Solvent beads placed between two calls of a build's progress callback.
const SOLVENT_PROGRESS_EVERY: usize = 1 << 20;

/// Builds the system of `config`.
pub fn build(config: &Config) -> Result<Built, BuildError> {
    build_reporting(config, &mut |_, _| {})
}

/// Builds the system of `config`, telling `progress(placed, total)` how the solvent fill (the
/// long part of building a large system) goes.
pub fn build_reporting(config: &Config, progress: &mut dyn FnMut(usize, usize)) -> Result<Built, BuildError> {
    let bx = PeriodicBox::cubic(config.bx.length, 2.0)?;
    let l = config.bx.length;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(crate::rng_streams::build(config.run.seed));
    let names = ["S", "P", "B", "BS"];
    let mut sys = System::new(bx, names.iter().map(|n| ParticleType { name: (*n).into(), mass: 1.0 }).collect())?;
    let dpd = pair_force(config, None)?;
    let x = &config.crosslinks;
    sys.bonds.add_type(bond_types::NAMES[0], BondType::harmonic(config.polymers.bond_k, config.polymers.bond_l0))?;
    sys.bonds.add_type(bond_types::NAMES[1], x.bond_type())?;
    sys.bonds.add_type(bond_types::NAMES[2], x.bond_type())?;

    // Bacteria: random centres and axes, rejecting overlaps (axis segments closer than
    // 2R + 1, a bead's clearance on each side).
    let b = &config.bacteria;
    let h = 0.5 * b.length;
    let mut bacteria: Vec<Placement> = Vec::new();
    let mut attempts = 0usize;
    while bacteria.len() < b.count {
        attempts += 1;
        if attempts > 20_000 * b.count.max(1) {
            return Err(BuildError::DoesNotFit(format!(
                "could place only {} of {} bacteria without overlap in a box of edge {l}; raise `box.length` or lower `bacteria.count`",
                bacteria.len(),
                b.count
            )));
        }
        let c = [rng.random::<f64>() * l, rng.random::<f64>() * l, rng.random::<f64>() * l];
        let u = random_unit(&mut rng);
        let clear = bacteria.iter().all(|o| {
            let d = bx.minimum_image(sub(c, o.centre));
            segment_segment(d, o.axis, u, h) > 2.0 * b.radius + 1.0
        });
        if clear {
            bacteria.push(Placement { centre: c, axis: u });
        }
    }
    let inside = |r: [f64; 3], margin: f64| {
        bacteria.iter().any(|o| point_segment(bx.minimum_image(sub(r, o.centre)), o.axis, h) < b.radius + margin)
    };
    let mut roles = Vec::new();
    let shell = spherocylinder_shell(b.radius, b.length, b.beads);
    let n_sticky_each = (b.sticky_fraction * b.beads as f64).round() as usize;
    for (body, o) in bacteria.iter().enumerate() {
        let rot = rotation_to(o.axis);
        // Sticky beads: a random subset of size round(r · beads).
        let mut order: Vec<usize> = (0..b.beads).collect();
        for k in (1..order.len()).rev() {
            let j = rng.random_range(0..=k);
            order.swap(k, j);
        }
        let mut sticky = vec![false; b.beads];
        for &k in &order[..n_sticky_each] {
            sticky[k] = true;
        }
        let mut tags = Vec::with_capacity(b.beads);
        for (k, p) in shell.iter().enumerate() {
            let q: [f64; 3] = std::array::from_fn(|r| (0..3).map(|c| rot[r][c] * p[c]).sum::<f64>());
            let kind = if sticky[k] { types::STICKY } else { types::BACTERIUM };
            let tag = sys.add_particle([o.centre[0] + q[0], o.centre[1] + q[1], o.centre[2] + q[2]], kind)?;
            roles.push(if sticky[k] { Role::Sticky(body as u32) } else { Role::Inert });
            tags.push(tag);
        }
        let id = sys.add_body(tags)?;
        if b.core == CoreKind::Wall {
            // The core on the sphero-cylinder's axis, with the shell's radius: it acts only
            // inside the surface on which the shell beads sit.
            let body = &mut sys.bodies[id];
            let ends = [-h, h].map(|s| body.offset_in_body(std::array::from_fn(|k| o.centre[k] + s * o.axis[k])));
            body.core = Some(Core::new(ends, b.radius, b.core_range, b.core_strength)?);
        }
    }
    // Chains: random walks whose beads stay at least half a bead outside every shell.
    let p = &config.polymers;
    for chain in 0..p.chains {
        let mut prev: Option<(u32, [f64; 3])> = None;
        for _ in 0..p.length {
            let mut tries = 0;
            let r = loop {
                tries += 1;
                if tries > 10_000 {
                    return Err(BuildError::DoesNotFit(format!(
                        "could not grow chain {chain} around the bacteria; raise `box.length` or lower `bacteria.count`"
                    )));
                }
                let r = match prev {
                    None => [rng.random::<f64>() * l, rng.random::<f64>() * l, rng.random::<f64>() * l],
                    Some((_, q)) => {
                        let u = random_unit(&mut rng);
                        [q[0] + p.bond_l0 * u[0], q[1] + p.bond_l0 * u[1], q[2] + p.bond_l0 * u[2]]
                    }
                };
                if !inside(r, 0.5) {
                    break r;
                }
            };
            let tag = sys.add_particle(r, types::POLYMER)?;
            roles.push(Role::Polymer(chain as u32));
            if let Some((t, _)) = prev {
                sys.bonds.add(t, tag, bond_types::BACKBONE)?;
            }
            prev = Some((tag, r));
        }
    }
    // Solvent at density ρ in the volume outside the bacteria (the polymer beads count
    // towards ρ); none inside a shell, nor in the shell's own layer (within SHELL_LAYER of
    // its surface), from where the overlap with the shell beads would push beads inside.
    let counts = BeadCounts::of(config);
    let n_solvent = counts.solvent;
    let mut placed = 0;
    while placed < n_solvent {
        let r = [rng.random::<f64>() * l, rng.random::<f64>() * l, rng.random::<f64>() * l];
        if !inside(r, SHELL_LAYER) {
            sys.add_particle(r, types::SOLVENT)?;
            roles.push(Role::Inert);
            placed += 1;
            if placed % SOLVENT_PROGRESS_EVERY == 0 {
                progress(placed, n_solvent);
            }
        }
    }
    progress(n_solvent, n_solvent);
    sys.thermalize(1.0, config.run.seed);
    let report = BuildReport {
        n_beads: sys.particles.len(),
        n_solvent,
        n_polymer: counts.polymer,
        n_shell: counts.shell,
        n_sticky: bacteria.len() * n_sticky_each,
        bacteria_volume_fraction: counts.bacteria_volume / bx.volume(),
        density_outside: (n_solvent + counts.polymer) as f64 / (bx.volume() - counts.bacteria_volume),
    };
    Ok(Built { system: sys, dpd, roles, bacteria, report })
}
