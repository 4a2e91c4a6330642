//! The biofilm configuration: one TOML schema for every parameter of the model, with defaults,
//! presets, range checks that name the key, and a commented rendering (`biofilm config`).
//!
//! Units: lengths in rc, energies in kBT, times in τ0. Harmonic bonds use U = K (l − l0)².

use biofilm_engine::{BondType, Integrator, Wall};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A configuration problem, naming the key.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The TOML could not be parsed into the schema (unknown key, wrong type, syntax).
    #[error("{0}")]
    Parse(String),
    /// A value is out of range.
    #[error("invalid value for `{key}`: {value}; allowed: {allowed}")]
    Invalid {
        /// Dotted key, e.g. `crosslinks.e_a`.
        key: String,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
}

/// The largest ω·h a bond may take, ω = 2√K its angular frequency and h the bond substep
/// ([`Config::validate`]): velocity Verlet's bond-length variance is then about (ω h)²/4 = 10 %
/// too wide.
pub const MAX_OMEGA_STEP: f64 = 0.63;

/// A key's value in a stored configuration written before the key existed.
#[derive(Clone, Copy, Debug)]
pub enum LegacyValue {
    /// A string value.
    Str(&'static str),
    /// An integer value.
    Int(i64),
    /// A float value.
    Float(f64),
}

impl LegacyValue {
    fn to_value(self) -> toml::Value {
        match self {
            Self::Str(s) => toml::Value::String(s.into()),
            Self::Int(i) => toml::Value::Integer(i),
            Self::Float(x) => toml::Value::Float(x),
        }
    }
}

/// The keys added after the first versions, as (section, key, value), with the value that
/// reproduces what the versions before them ran: velocity Verlet (`run.integrator`, whose
/// default became `shardlow-midpoint` on 2026-12-16), no bond substeps (`run.bond_substeps`,
/// default 8 since then), no settling of a fresh start (`run.settle`) and the paper's harmonic
/// crosslink (`crosslinks.bond`). [`Config::from_stored_toml`] reads output directories with
/// them, so that a run or sweep written before a key existed resumes as it ran.
pub const LEGACY_KEYS: [(&str, &str, LegacyValue); 5] = [
    ("run", "integrator", LegacyValue::Str("velocity-verlet")),
    ("run", "bond_substeps", LegacyValue::Int(1)),
    ("run", "settle", LegacyValue::Float(0.0)),
    ("crosslinks", "bond", LegacyValue::Str("harmonic")),
    ("bacteria", "core", LegacyValue::Str("none")),
];

fn invalid(key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { key: key.into(), value: value.to_string(), allowed: allowed.into() }
}

/// Box and density.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxConfig {
    /// Edge of the cubic periodic box (rc).
    pub length: f64,
    /// Total bead number density ρ (beads per rc³), solvent filling what the rest leaves.
    pub density: f64,
}

/// DPD pair coefficients for the species s (solvent), p (EPS polymer), b (bacterial shell).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Interactions {
    /// Friction γ of every pair (σ² = 2γkBT).
    pub gamma: f64,
    /// Repulsion A between solvent beads.
    pub a_ss: f64,
    /// Repulsion A solvent–polymer.
    pub a_sp: f64,
    /// Repulsion A solvent–bacterium.
    pub a_sb: f64,
    /// Repulsion A polymer–polymer.
    pub a_pp: f64,
    /// Repulsion A polymer–bacterium.
    pub a_pb: f64,
    /// Repulsion A bacterium–bacterium (beads of different bacteria).
    pub a_bb: f64,
    /// Whether bonded pairs (backbone and crosslinks) keep their DPD pair force.
    pub bonded_pairs_interact: bool,
}

/// Bacteria: rigid sphero-cylindrical shells of beads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bacteria {
    /// Number of bacteria.
    pub count: usize,
    /// Radius R of the cylinder and of the caps (rc).
    pub radius: f64,
    /// Length Lc of the cylindrical part (rc).
    pub length: f64,
    /// Beads on each shell.
    pub beads: usize,
    /// Sticky-area fraction r: the fraction of each shell's beads that can hold a crosslink.
    pub sticky_fraction: f64,
    /// What keeps other beads out of a bacterium: an excluded-volume wall on its axis, or the
    /// bead shell alone.
    pub core: CoreKind,
    /// The wall's range w (rc): over this depth below the shell's surface its push rises from 0
    /// to `core_strength`.
    pub core_range: f64,
    /// The wall's full push F_max (kBT/rc), kept from depth w to the axis.
    pub core_strength: f64,
}

/// What keeps the fluid and the chains out of a bacterium.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CoreKind {
    /// Ours (the default in every preset): an excluded-volume core on the axis of the
    /// sphero-cylinder (`biofilm_engine::Core`) that acts only inside the shell's surface (at
    /// distances below R from the axis segment) and pushes every bead that is not one of the
    /// shell's out through it: F = F_max min(δ/w, 1) at the depth δ below the surface. The
    /// paper's cells are meant to be impenetrable; a shell of soft beads alone is not.
    Wall,
    /// The literal bead shell, as the paper describes it: under the fluid's pressure, beads
    /// squeeze between the shell beads and stay inside (about one per 1000 τ0 per four
    /// bacteria of the default biofilm). For comparison.
    None,
}

/// EPS polymers: freely jointed bead–spring chains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Polymers {
    /// Number of chains.
    pub chains: usize,
    /// Beads per chain.
    pub length: usize,
    /// Backbone stiffness K_p (U = K_p (l − l0)²).
    pub bond_k: f64,
    /// Backbone rest length l0 (rc).
    pub bond_l0: f64,
}

/// Which kinetic Monte Carlo scheme updates the crosslinks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// The paper's: a fixed number of events per window, each chosen with probability λ/Σλ.
    Paper,
    /// Exact stochastic simulation inside each window at rates ν·λ.
    Ssa,
}

/// The crosslink's bond potential.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CrosslinkBond {
    /// The paper's: U = K (l − l_CL)², and a crosslink longer than R_max breaks at the next
    /// update. Nothing forms beyond r_max, so these forced breaks have no reverse and the
    /// kinetics leaves detailed balance wherever crosslinks reach R_max.
    Harmonic,
    /// Ours: the harmonic bond plus a stiff harmonic wall (`biofilm_engine::Wall`,
    /// U_w = ε x², x = (l − wall_from)/(R_max − wall_from), ε at R_max) that keeps crosslinks
    /// short of R_max but for a Boltzmann weight of about e^−ε, with creation over the whole range
    /// [0, R_max] and the rate law's U_bs the full bond energy: every event has its reverse, and a
    /// crosslink's stationary length distribution is the Boltzmann one of the extended
    /// Hamiltonian. The rare crosslink that still passes R_max breaks as with `harmonic`, and is
    /// counted as forced.
    Confined,
}

/// Crosslinks and their kinetics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Crosslinks {
    /// Stiffness K_CL (U = K_CL (l − l_CL)²).
    pub k: f64,
    /// Rest length l_CL (rc).
    pub l0: f64,
    /// Binding energy E_e of a polymer–polymer crosslink (kBT).
    pub e_pp: f64,
    /// Binding energy E_e of a polymer–bacterium crosslink (kBT).
    pub e_pb: f64,
    /// Activation energy E_a (kBT).
    pub e_a: f64,
    /// Update interval τ_G (τ0); must be a whole number of time steps. The kinetics runs from
    /// the first step on, in equilibration too, at every multiple of τ_G (every protocol:
    /// `run`, sweeps, `rheo`, `bench`).
    pub tau_g: f64,
    /// Smallest distance at which a crosslink can form (rc).
    pub r_min: f64,
    /// Largest distance at which a crosslink can form (rc).
    pub r_max: f64,
    /// R_max (rc): a crosslink stretched beyond it breaks at the next update (a forced break).
    /// With the `confined` bond, where its wall reaches `wall_energy`.
    pub r_break: f64,
    /// The crosslink's bond: the paper's `harmonic` one with forced breaks past R_max, or
    /// `confined`, which keeps detailed balance.
    pub bond: CrosslinkBond,
    /// `confined` bond: where its wall begins (rc).
    pub wall_from: f64,
    /// `confined` bond: the wall's energy ε at R_max (kBT).
    pub wall_energy: f64,
    /// Kinetic scheme.
    pub scheme: Scheme,
    /// `paper` scheme: events per window.
    pub events_per_window: usize,
    /// `ssa` scheme: attempt frequency ν (per τ0).
    pub attempt_frequency: f64,
}

/// Integration, run lengths and output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Run {
    /// Time step dt (τ0).
    pub dt: f64,
    /// How the DPD thermostat is integrated: `velocity-verlet` (Groot–Warren, LAMMPS `pair dpd`;
    /// its temperature rises with dt), `shardlow` (an exact pairwise thermostat step of its
    /// own before each step, [`biofilm_engine::shardlow`]) or `shardlow-midpoint` (that step
    /// between two half drifts, which keeps the fluid's structure and dynamics at dt = 0.04:
    /// the default).
    pub integrator: Integrator,
    /// Substeps of the bond forces (backbone and crosslinks) per step, r-RESPA
    /// ([`biofilm_engine::Settings::bond_substeps`]): stiff crosslinks (K_CL = 300) widen under
    /// velocity Verlet as dt grows, and n substeps integrate them on dt/n. 1 = none.
    pub bond_substeps: u32,
    /// Settling before a fresh run (τ0): the fluid and chains relax around the bacteria with the
    /// shell repulsion raised to `settle_repulsion`, so that the rush into the solvent-free layer
    /// the builder leaves around each shell pushes no bead through it; then the clock starts at
    /// 0. 0 skips it. Ours, not the paper's: without it a solvent bead entered a shell within the
    /// first τ0 in 3 of 8 seeds of the default biofilm, and none in 8 with it.
    pub settle: f64,
    /// Repulsion A between the shells and the solvent and polymer beads while settling.
    pub settle_repulsion: f64,
    /// Verlet skin (rc); a performance setting, results do not depend on it.
    pub skin: f64,
    /// Equilibration (τ0): the crosslink kinetics already runs; plateau values are taken from
    /// production only.
    pub equilibration: f64,
    /// Production (τ0), where the steady state is looked for.
    pub production: f64,
    /// Interval of the CSV time series (τ0).
    pub thermo_every: f64,
    /// Interval of trajectory frames (τ0).
    pub trajectory_every: f64,
    /// Interval of checkpoints for `biofilm run --resume` (τ0).
    pub checkpoint_every: f64,
    /// Random seed of the whole run (structure, velocities, pair noise, kinetics).
    pub seed: u64,
    /// Worker threads (results are bit-identical for any number).
    pub threads: usize,
}

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Box and density.
    #[serde(rename = "box")]
    pub bx: BoxConfig,
    /// Pair coefficients.
    pub interactions: Interactions,
    /// Bacteria.
    pub bacteria: Bacteria,
    /// EPS polymers.
    pub polymers: Polymers,
    /// Crosslinks and kinetics.
    pub crosslinks: Crosslinks,
    /// Integration and output.
    pub run: Run,
}

impl Default for BoxConfig {
    fn default() -> Self {
        Self { length: 16.0, density: 3.0 }
    }
}

impl Default for Interactions {
    fn default() -> Self {
        Self {
            gamma: 4.5,
            a_ss: 25.0,
            a_sp: 25.0,
            a_sb: 25.0,
            a_pp: 30.0,
            a_pb: 30.0,
            a_bb: 30.0,
            bonded_pairs_interact: true,
        }
    }
}

impl Default for Bacteria {
    fn default() -> Self {
        Self {
            count: 4,
            radius: 2.0,
            length: 5.0,
            beads: 440,
            sticky_fraction: 0.2,
            core: CoreKind::Wall,
            // Ours: the ramp's stiffness F_max/w = 200 kBT/rc² outweighs the curvature of the
            // shell's own barrier in a gap between three shell beads (3 A (1 − r)/r ≈ 180 at
            // A = 25, r = 0.29), so a bead that has crossed the shell's bead plane is pushed
            // back out, and half an rc in it has climbed U = 25 kBT of wall; the push deeper
            // in, F_max = 100 = 4 A, drives out a bead from anywhere inside. ω·dt = √200 · 0.04
            // = 0.57 at the long step (MAX_OMEGA_STEP = 0.63).
            core_range: 0.5,
            core_strength: 100.0,
        }
    }
}

impl Default for Polymers {
    fn default() -> Self {
        Self { chains: 16, length: 50, bond_k: 30.0, bond_l0: 0.7 }
    }
}

impl Crosslinks {
    /// The crosslink's bond as the engine computes it: the one place its energy is defined, for
    /// the dynamics and for the rate law alike.
    pub fn bond_type(&self) -> BondType {
        let harmonic = BondType::harmonic(self.k, self.l0);
        match self.bond {
            CrosslinkBond::Harmonic => harmonic,
            CrosslinkBond::Confined => {
                harmonic.with_wall(Wall { from: self.wall_from, to: self.r_break, energy: self.wall_energy })
            }
        }
    }
}

impl Default for Crosslinks {
    fn default() -> Self {
        Self {
            k: 30.0,
            l0: 0.5,
            e_pp: 4.0,
            e_pb: 4.0,
            e_a: 4.0,
            tau_g: 2.0,
            r_min: 0.0,
            r_max: 1.0,
            r_break: 1.0,
            bond: CrosslinkBond::Harmonic,
            // Ours: the wall takes the outer half of the range between l_CL and R_max and
            // reaches 20 kBT at R_max, so a crosslink gets there with a weight of about e^−20,
            // while its stiffness ε/0.25² = 320 kBT/rc² (U = K x²) keeps ω·dt = 2√K·dt = 0.36
            // at dt = 0.01.
            wall_from: 0.75,
            wall_energy: 20.0,
            scheme: Scheme::Ssa,
            events_per_window: 1,
            // Ours: fast enough that the default system reaches a steady crosslink population
            // within about 100 τ0 (at ν = 1 it still grew after 300 τ0).
            attempt_frequency: 20.0,
        }
    }
}

impl Default for Run {
    /// The accurate settings at the long step (issue 13, README "Time step and integrator"):
    /// `shardlow-midpoint` at dt = 0.04 with 8 bond substeps and a skin of 0.45, which keep T,
    /// P, g(r), D and η of the fluid and the crosslink widths and counts of the biofilm up to
    /// K_CL = 300 within their errors of dt = 0.005, at 1.2–1.3 times the speed per τ0 of
    /// velocity Verlet at 0.01, in one process and on ranks.
    fn default() -> Self {
        Self { dt: 0.04, integrator: Integrator::ShardlowMidpoint, bond_substeps: 8, skin: 0.45, ..Self::classic() }
    }
}

impl Run {
    /// The integration the studies under `docs/studies` ran with, as LAMMPS `pair dpd` does:
    /// velocity Verlet at dt = 0.01 without substeps, skin 0.3 (the `study` preset keeps it,
    /// so that they reproduce from their configurations).
    pub fn classic() -> Self {
        Self {
            dt: 0.01,
            integrator: Integrator::VelocityVerlet,
            bond_substeps: 1,
            settle: 1.0,
            settle_repulsion: 75.0,
            skin: 0.3,
            equilibration: 20.0,
            // Long enough that the second half of production is a plateau for both channels
            // (at 300 τ0 N_pp was still creeping up through the third quarter).
            production: 600.0,
            thermo_every: 1.0,
            trajectory_every: 20.0,
            checkpoint_every: 50.0,
            seed: 1,
            threads: 2,
        }
    }
}

/// One key of [`Config::documented_toml`]: name, value, comment.
type DocumentedKey = (&'static str, toml::Value, &'static str);

/// One section of [`Config::documented_toml`]: table name, what it holds, its keys.
type DocumentedSection = (&'static str, &'static str, Vec<DocumentedKey>);

/// The named presets.
pub const PRESETS: [&str; 3] = ["default", "paper", "study"];

/// The paper's box edge (rc).
pub const PAPER_BOX: f64 = 45.0;
/// The paper's number of bacteria (of 440 beads each).
pub const PAPER_BACTERIA: usize = 184;
/// The paper's number of EPS chains.
pub const PAPER_CHAINS: usize = 80;
/// The paper's chain length (beads).
pub const PAPER_CHAIN_LENGTH: usize = 100;

/// The paper's composition in a box near a given size: what [`Config::paper_at_box`] chose.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperComposition {
    /// The box edge asked for (rc).
    pub asked: f64,
    /// The box edge chosen (rc): the one whose volume holds the bacteria at the paper's volume
    /// fraction exactly.
    pub length: f64,
    /// Bacteria.
    pub bacteria: usize,
    /// Chains of [`PAPER_CHAIN_LENGTH`].
    pub chains: usize,
    /// Shell beads per polymer bead, and the paper's.
    pub shell_per_polymer: (f64, f64),
}

impl PaperComposition {
    /// The composition as comment lines for the top of a configuration file.
    pub fn comment(&self) -> String {
        format!(
            "# The paper's composition scaled to a box near {asked}: {b} bacteria and {c} chains of {n} in a box of\n\
             # {l:.3} (the box whose volume holds {b} bacteria at the paper's volume fraction, {b0} in 45³),\n\
             # {ratio:.2} shell beads per polymer bead (the paper's {paper:.2}, {dev:+.1} %), chains of {n} as the paper's.\n",
            asked = self.asked,
            b = self.bacteria,
            c = self.chains,
            n = PAPER_CHAIN_LENGTH,
            l = self.length,
            b0 = PAPER_BACTERIA,
            ratio = self.shell_per_polymer.0,
            paper = self.shell_per_polymer.1,
            dev = 100.0 * (self.shell_per_polymer.0 / self.shell_per_polymer.1 - 1.0),
        )
    }
}

impl Config {
    /// A named preset: `default` (small: 4 bacteria, 16 chains of 50, box 16, a few minutes on
    /// 2 cores) or `paper` (the paper's 184 bacteria of 440 beads and 80 chains of 100 at ρ = 3,
    /// in a box of edge 45: about 273 000 beads, bacteria filling ~19 % of the volume, and the
    /// paper's protocol of 10⁵ τ0 equilibration and 2·10⁵ τ0 production) or `study` (one point
    /// of the built-in sweeps: box 12, 2 bacteria, 12 chains of 30, about 5 300 beads, attempt
    /// frequency ν = 100/τ0 so that crosslinks at E_e = 4 live ~30 τ0 and a 300 τ0 production
    /// spans several lifetimes; under a minute on one core).
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        match name {
            "default" => Ok(Self::default()),
            "study" => {
                let mut c = Self { run: Run::classic(), ..Self::default() };
                c.bx.length = 12.0;
                c.bacteria.count = 2;
                c.polymers = Polymers { chains: 12, length: 30, ..Polymers::default() };
                c.crosslinks.attempt_frequency = 100.0;
                c.run.equilibration = 10.0;
                c.run.production = 300.0;
                c.run.trajectory_every = 50.0;
                c.run.checkpoint_every = 50.0;
                c.run.threads = 1;
                Ok(c)
            }
            "paper" => {
                let mut c = Self::default();
                c.bx.length = PAPER_BOX;
                c.bacteria.count = PAPER_BACTERIA;
                c.polymers = Polymers { chains: PAPER_CHAINS, length: PAPER_CHAIN_LENGTH, ..Polymers::default() };
                // The paper's kinetics: one event per window of τ_G = 2 τ0. Its N_G = 10⁵ MC
                // events are the 10⁵ windows of its 2·10⁵ τ0 production; our kinetics also runs
                // during the 10⁵ τ0 equilibration (5·10⁴ more events), which the paper leaves open.
                c.crosslinks.scheme = Scheme::Paper;
                c.crosslinks.events_per_window = 1;
                c.run.equilibration = 1e5;
                c.run.production = 2e5;
                c.run.trajectory_every = 1000.0;
                c.run.thermo_every = 10.0;
                c.run.checkpoint_every = 1000.0;
                Ok(c)
            }
            other => Err(invalid("preset", other, format!("one of {PRESETS:?}"))),
        }
    }

    /// The `paper` preset at the paper's composition in a box near `length`: bacteria and chains
    /// of 100 in the paper's proportions, the box sized so that the bacteria fill the paper's
    /// volume fraction exactly. For each chain count, the bacteria count nearest the paper's
    /// shell-to-polymer ratio is taken, and of those within 10 % of that ratio the one whose box
    /// is nearest `length` wins. At 16 that is 9 bacteria and 4 chains in a box of 16.46.
    pub fn paper_at_box(length: f64) -> Result<(Self, PaperComposition), ConfigError> {
        if !(length.is_finite() && length > 0.0) {
            return Err(invalid("--box", length, "a positive box edge (rc)"));
        }
        let beads = Bacteria::default().beads as f64;
        let paper_ratio = PAPER_BACTERIA as f64 * beads / (PAPER_CHAINS * PAPER_CHAIN_LENGTH) as f64;
        let box_of = |b: usize| PAPER_BOX * (b as f64 / PAPER_BACTERIA as f64).cbrt();
        let ratio = |b: usize, c: usize| b as f64 * beads / (c * PAPER_CHAIN_LENGTH) as f64;
        let best = (1..=PAPER_CHAINS * 64)
            .flat_map(|c| {
                let ideal = c as f64 * PAPER_CHAIN_LENGTH as f64 * paper_ratio / beads;
                [ideal.floor() as usize, ideal.ceil() as usize].map(move |b| (b, c))
            })
            .filter(|&(b, c)| b > 0 && (ratio(b, c) / paper_ratio - 1.0).abs() <= 0.10)
            .min_by(|x, y| (box_of(x.0) - length).abs().total_cmp(&(box_of(y.0) - length).abs()))
            .expect("chains up to 64× the paper's cover every box");
        let (bacteria, chains) = best;
        let mut c = Self::preset("paper")?;
        c.bx.length = box_of(bacteria);
        c.bacteria.count = bacteria;
        c.polymers.chains = chains;
        c.validate()?;
        let composition = PaperComposition {
            asked: length,
            length: c.bx.length,
            bacteria,
            chains,
            shell_per_polymer: (ratio(bacteria, chains), paper_ratio),
        };
        Ok((c, composition))
    }

    /// Parses TOML (missing keys take their defaults) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Parses a configuration this tool wrote into an output directory (a run's `config.toml`,
    /// a sweep's `base.toml`): as [`Self::from_toml`], but a key that did not exist yet when
    /// the file was written takes the value of [`LEGACY_KEYS`], which is what that version ran,
    /// rather than today's default (the integrator's default changed after the key was added).
    pub fn from_stored_toml(text: &str) -> Result<Self, ConfigError> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        for (section, key, value) in LEGACY_KEYS {
            let entry = table.entry(section).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(t) = entry.as_table_mut() {
                t.entry(key).or_insert_with(|| value.to_value());
            }
        }
        let c: Config =
            toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// The dotted keys whose values differ between `self` and `other`, in key order, each as
    /// "key: A here, B there" (for errors that refuse a changed configuration).
    pub fn differences(&self, other: &Config) -> Vec<String> {
        let flat = |c: &Config| -> Vec<(String, String)> {
            let v = toml::Value::try_from(c).expect("a configuration serialises");
            let mut out = Vec::new();
            for (section, table) in v.as_table().into_iter().flatten() {
                for (key, value) in table.as_table().into_iter().flatten() {
                    out.push((format!("{section}.{key}"), value.to_string()));
                }
            }
            out
        };
        let theirs = flat(other);
        flat(self)
            .into_iter()
            .filter_map(|(key, mine)| {
                let other = theirs.iter().find(|(k, _)| *k == key).map_or("absent".into(), |(_, v)| v.clone());
                (other != mine).then(|| format!("{key}: {mine} here, {other} there"))
            })
            .collect()
    }

    /// This configuration with the dotted `key` (e.g. `bacteria.sticky_fraction`) set to `value`,
    /// validated. An integer given for a float key is taken as that float; a key that does not
    /// exist or a value of the wrong type is an error naming the key.
    pub fn with_override(&self, key: &str, value: &toml::Value) -> Result<Self, ConfigError> {
        self.with_overrides([(key, value)])
    }

    /// [`Self::with_override`] for several keys at once, validated once all are set (so that
    /// keys that must agree, as `run.dt` and the intervals that are multiples of it, may be
    /// changed together in any order).
    pub fn with_overrides<'a>(
        &self,
        pairs: impl IntoIterator<Item = (&'a str, &'a toml::Value)>,
    ) -> Result<Self, ConfigError> {
        let mut root = toml::Value::try_from(self).map_err(|e| ConfigError::Parse(e.to_string()))?;
        let mut keys = Vec::new();
        for (key, value) in pairs {
            let (section, field) =
                key.split_once('.').ok_or_else(|| invalid(key, value, "a dotted key `section.field`"))?;
            let slot = root
                .get_mut(section)
                .and_then(|t| t.get_mut(field))
                .ok_or_else(|| invalid(key, value, "a key that `biofilm config` lists"))?;
            *slot = match (&*slot, value) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
                (old, new) if old.same_type(new) => new.clone(),
                (old, new) => {
                    return Err(invalid(
                        key,
                        new,
                        format!("a value of type {} (the default is {old})", old.type_str()),
                    ));
                }
            };
            keys.push(key);
        }
        let c = Config::deserialize(root).map_err(|e| ConfigError::Parse(format!("`{}`: {e}", keys.join("`, `"))))?;
        c.validate()?;
        Ok(c)
    }

    /// Number of time steps in a duration of `t` τ0, which must be a whole number of steps.
    pub fn steps(&self, key: &str, t: f64) -> Result<u64, ConfigError> {
        let n = t / self.run.dt;
        if !(n.is_finite() && n >= 0.0 && (n - n.round()).abs() < 1e-6 * n.max(1.0)) {
            return Err(invalid(key, t, format!("a non-negative multiple of run.dt = {}", self.run.dt)));
        }
        Ok(n.round() as u64)
    }

    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v > 0.0 && v.is_finite() { Ok(()) } else { Err(invalid(key, v, "a positive finite number")) }
        };
        let non_negative = |key: &str, v: f64| {
            if v >= 0.0 && v.is_finite() { Ok(()) } else { Err(invalid(key, v, "a finite number ≥ 0")) }
        };
        positive("box.length", self.bx.length)?;
        positive("box.density", self.bx.density)?;
        let i = &self.interactions;
        non_negative("interactions.gamma", i.gamma)?;
        for (k, v) in
            [("a_ss", i.a_ss), ("a_sp", i.a_sp), ("a_sb", i.a_sb), ("a_pp", i.a_pp), ("a_pb", i.a_pb), ("a_bb", i.a_bb)]
        {
            if !v.is_finite() {
                return Err(invalid(&format!("interactions.{k}"), v, "a finite repulsion"));
            }
        }
        let b = &self.bacteria;
        positive("bacteria.radius", b.radius)?;
        non_negative("bacteria.length", b.length)?;
        if b.count > 0 && b.beads < 4 {
            return Err(invalid("bacteria.beads", b.beads, "at least 4 beads per shell"));
        }
        if !(0.0..=1.0).contains(&b.sticky_fraction) {
            return Err(invalid("bacteria.sticky_fraction", b.sticky_fraction, "a fraction r in [0, 1]"));
        }
        if b.core == CoreKind::Wall {
            if !(b.core_range > 0.0 && b.core_range <= b.radius) {
                return Err(invalid(
                    "bacteria.core_range",
                    b.core_range,
                    format!("a depth in (0, bacteria.radius = {}] (rc)", b.radius),
                ));
            }
            positive("bacteria.core_strength", b.core_strength)?;
        }
        let p = &self.polymers;
        if p.chains > 0 && p.length < 2 {
            return Err(invalid("polymers.length", p.length, "at least 2 beads per chain"));
        }
        non_negative("polymers.bond_k", p.bond_k)?;
        positive("polymers.bond_l0", p.bond_l0)?;
        let x = &self.crosslinks;
        non_negative("crosslinks.k", x.k)?;
        non_negative("crosslinks.l0", x.l0)?;
        for (k, v) in [("e_pp", x.e_pp), ("e_pb", x.e_pb)] {
            if !v.is_finite() {
                return Err(invalid(&format!("crosslinks.{k}"), v, "a finite binding energy"));
            }
        }
        non_negative("crosslinks.e_a", x.e_a)?;
        positive("crosslinks.tau_g", x.tau_g)?;
        non_negative("crosslinks.r_min", x.r_min)?;
        if !(x.r_max > x.r_min && x.r_max.is_finite()) {
            return Err(invalid("crosslinks.r_max", x.r_max, format!("a finite distance above r_min = {}", x.r_min)));
        }
        positive("crosslinks.r_break", x.r_break)?;
        if x.bond == CrosslinkBond::Confined {
            if x.r_min != 0.0 {
                return Err(invalid(
                    "crosslinks.r_min",
                    x.r_min,
                    "0 with bond = \"confined\" (creation must reach every length a crosslink can take)",
                ));
            }
            if x.r_max != x.r_break {
                return Err(invalid(
                    "crosslinks.r_max",
                    x.r_max,
                    format!(
                        "r_break = {} with bond = \"confined\" (creation must reach every length a crosslink can take)",
                        x.r_break
                    ),
                ));
            }
            if !(x.wall_from >= 0.0 && x.wall_from < x.r_break) {
                return Err(invalid(
                    "crosslinks.wall_from",
                    x.wall_from,
                    format!("a length in [0, r_break = {}) where the wall begins", x.r_break),
                ));
            }
            positive("crosslinks.wall_energy", x.wall_energy)?;
        }
        let range = 1.0 + self.run.skin;
        if x.r_max > range {
            return Err(invalid(
                "crosslinks.r_max",
                x.r_max,
                format!("at most cutoff + skin = {range} (candidates come from the neighbour list)"),
            ));
        }
        if x.scheme == Scheme::Paper && x.events_per_window == 0 {
            return Err(invalid("crosslinks.events_per_window", 0, "at least 1"));
        }
        positive("crosslinks.attempt_frequency", x.attempt_frequency)?;
        let r = &self.run;
        positive("run.dt", r.dt)?;
        if r.bond_substeps == 0 {
            return Err(invalid("run.bond_substeps", r.bond_substeps, "at least 1 (1 = no substeps)"));
        }
        self.stiffness_fits_step()?;
        non_negative("run.settle", r.settle)?;
        positive("run.settle_repulsion", r.settle_repulsion)?;
        positive("run.skin", r.skin)?;
        non_negative("run.equilibration", r.equilibration)?;
        non_negative("run.production", r.production)?;
        positive("run.thermo_every", r.thermo_every)?;
        positive("run.trajectory_every", r.trajectory_every)?;
        positive("run.checkpoint_every", r.checkpoint_every)?;
        if r.threads == 0 {
            return Err(invalid("run.threads", 0, "at least 1"));
        }
        self.steps("crosslinks.tau_g", x.tau_g)?;
        self.steps("run.settle", r.settle)?;
        self.steps("run.equilibration", r.equilibration)?;
        self.steps("run.production", r.production)?;
        self.steps("run.thermo_every", r.thermo_every)?;
        self.steps("run.trajectory_every", r.trajectory_every)?;
        self.steps("run.checkpoint_every", r.checkpoint_every)?;
        // The bacteria must fit: their total volume below the box volume, and one bacterium
        // (with a bead's clearance) shorter than the box.
        let v_box = self.bx.length.powi(3);
        let (rad, lc) = (b.radius + 0.5, b.length);
        let v_one = std::f64::consts::PI * rad * rad * lc + 4.0 / 3.0 * std::f64::consts::PI * rad.powi(3);
        if b.count > 0 && (lc + 2.0 * rad > self.bx.length || b.count as f64 * v_one > 0.6 * v_box) {
            return Err(invalid(
                "box.length",
                self.bx.length,
                format!(
                    "a box that holds {} bacteria of length {} and radius {} (their volume must stay below 60 % of the box)",
                    b.count,
                    lc + 2.0 * b.radius,
                    b.radius
                ),
            ));
        }
        if self.bx.length < 2.0 * range {
            return Err(invalid(
                "box.length",
                self.bx.length,
                format!("at least twice cutoff + skin = {}", 2.0 * range),
            ));
        }
        Ok(())
    }

    /// Refuses a bond too stiff for the step it is integrated with. The stiffest bond is the
    /// backbone or the crosslink (with the `confined` wall's stiffness ε/(R_max − wall_from)²
    /// added), U = K (l − l0)², between two beads of unit mass: ω = √(2K/μ) = 2√K with μ = ½.
    /// Velocity Verlet samples such an oscillator's ⟨(l − l0)²⟩ too wide by about (ω h)²/4 at
    /// the substep h = dt / bond_substeps (and is unstable at ω h = 2), so ω h is held at or
    /// below [`MAX_OMEGA_STEP`]: 10 % on the bond-length variance.
    fn stiffness_fits_step(&self) -> Result<(), ConfigError> {
        let x = &self.crosslinks;
        let wall = match x.bond {
            CrosslinkBond::Harmonic => 0.0,
            CrosslinkBond::Confined => x.wall_energy / (x.r_break - x.wall_from).powi(2),
        };
        let (k, which) = if self.polymers.bond_k >= x.k + wall {
            (self.polymers.bond_k, format!("the backbone's K_p = {}", self.polymers.bond_k))
        } else if wall > 0.0 {
            (x.k + wall, format!("the confined crosslink's K_CL + ε/(R_max − wall_from)² = {}", x.k + wall))
        } else {
            (x.k, format!("the crosslink's K_CL = {}", x.k))
        };
        let r = &self.run;
        let b = &self.bacteria;
        if b.core == CoreKind::Wall && b.count > 0 {
            // A bead of unit mass against a body of hundreds: ω = √k, integrated at the full
            // step (the wall is not a bond: the substeps do not take it).
            let k_wall = b.core_strength / b.core_range;
            let omega = k_wall.sqrt();
            if omega * r.dt > MAX_OMEGA_STEP {
                return Err(invalid(
                    "bacteria.core_strength",
                    b.core_strength,
                    format!(
                        "at most {:.1} kBT/rc with core_range = {} at dt = {}: the wall's stiffness core_strength/core_range = {k_wall:.0} kBT/rc² gives ω = {omega:.1} per τ0, and ω·dt must stay ≤ {MAX_OMEGA_STEP} (or raise core_range, or lower run.dt)",
                        (MAX_OMEGA_STEP / r.dt).powi(2) * b.core_range,
                        b.core_range,
                        r.dt
                    ),
                ));
            }
        }
        let omega = 2.0 * k.sqrt();
        let h = r.dt / f64::from(r.bond_substeps);
        if omega * h > MAX_OMEGA_STEP {
            let needed = (omega * r.dt / MAX_OMEGA_STEP).ceil();
            return Err(invalid(
                "run.bond_substeps",
                r.bond_substeps,
                format!(
                    "at least {needed} at dt = {} for {which} (kBT/rc², U = K (l − l0)²): ω = 2√K = {omega:.1} per τ0 and ω·dt/bond_substeps must stay ≤ {MAX_OMEGA_STEP}, where velocity Verlet widens the bond-length variance by about 10 % (or lower run.dt)",
                    r.dt
                ),
            ));
        }
        Ok(())
    }

    /// Every section of the configuration with its keys, their values here and their comments
    /// (meaning and unit): the one list that [`Config::documented_toml`] and
    /// [`Config::documented_markdown`] render.
    fn documented_sections(&self) -> Vec<DocumentedSection> {
        vec![
            (
                "box",
                "Periodic cubic box.",
                vec![
                    ("length", self.bx.length.into(), "box edge (rc)"),
                    (
                        "density",
                        self.bx.density.into(),
                        "total bead number density ρ (per rc³); solvent fills the rest",
                    ),
                ],
            ),
            (
                "interactions",
                "DPD pair force F = [A w − γ w² (r̂·v) + σ w θ/√dt] r̂, w = 1 − r/rc, σ² = 2γkBT; s solvent, p polymer, b bacterium.",
                vec![
                    ("gamma", self.interactions.gamma.into(), "friction γ of every pair"),
                    ("a_ss", self.interactions.a_ss.into(), "repulsion A solvent–solvent (kBT/rc)"),
                    ("a_sp", self.interactions.a_sp.into(), "repulsion A solvent–polymer"),
                    ("a_sb", self.interactions.a_sb.into(), "repulsion A solvent–bacterium"),
                    ("a_pp", self.interactions.a_pp.into(), "repulsion A polymer–polymer"),
                    ("a_pb", self.interactions.a_pb.into(), "repulsion A polymer–bacterium"),
                    ("a_bb", self.interactions.a_bb.into(), "repulsion A between beads of different bacteria"),
                    (
                        "bonded_pairs_interact",
                        self.interactions.bonded_pairs_interact.into(),
                        "whether bonded pairs keep their DPD pair force",
                    ),
                ],
            ),
            (
                "bacteria",
                "Rigid sphero-cylindrical shells of beads.",
                vec![
                    ("count", (self.bacteria.count as i64).into(), "number of bacteria"),
                    ("radius", self.bacteria.radius.into(), "radius R of cylinder and caps (rc)"),
                    ("length", self.bacteria.length.into(), "length Lc of the cylindrical part (rc)"),
                    ("beads", (self.bacteria.beads as i64).into(), "beads per shell"),
                    (
                        "sticky_fraction",
                        self.bacteria.sticky_fraction.into(),
                        "sticky-area fraction r in [0, 1]: shell beads that can hold a crosslink",
                    ),
                    (
                        "core",
                        toml::Value::String(match self.bacteria.core {
                            CoreKind::Wall => "wall".into(),
                            CoreKind::None => "none".into(),
                        }),
                        "\"wall\" (ours: an excluded-volume core on the axis, acting only inside the shell's surface, pushes every other bead out with F = core_strength · min(δ/core_range, 1) at the depth δ below it, U = F_max δ²/(2w) then F_max (δ − w/2)) or \"none\" (the bead shell alone, which the fluid slowly fills)",
                    ),
                    (
                        "core_range",
                        self.bacteria.core_range.into(),
                        "wall: depth w below the shell's surface over which the push rises to core_strength (rc)",
                    ),
                    (
                        "core_strength",
                        self.bacteria.core_strength.into(),
                        "wall: full push F_max (kBT/rc); its stiffness F_max/w must keep √(F_max/w)·dt ≤ 0.63",
                    ),
                ],
            ),
            (
                "polymers",
                "EPS: freely jointed bead–spring chains; every polymer bead is a linker.",
                vec![
                    ("chains", (self.polymers.chains as i64).into(), "number of chains"),
                    ("length", (self.polymers.length as i64).into(), "beads per chain"),
                    ("bond_k", self.polymers.bond_k.into(), "backbone stiffness K_p (kBT/rc²)"),
                    ("bond_l0", self.polymers.bond_l0.into(), "backbone rest length (rc)"),
                ],
            ),
            (
                "crosslinks",
                "Reversible crosslinks: creation λc = exp(−E_a), breakage λb = exp(−(E_a − U_bs(l))), U_bs = U(l) − E_e with U the bond energy K (l − l0)² (plus the wall of a confined bond).",
                vec![
                    ("k", self.crosslinks.k.into(), "crosslink stiffness K_CL (kBT/rc²)"),
                    ("l0", self.crosslinks.l0.into(), "crosslink rest length l_CL (rc)"),
                    ("e_pp", self.crosslinks.e_pp.into(), "binding energy E_e of polymer–polymer crosslinks (kBT)"),
                    ("e_pb", self.crosslinks.e_pb.into(), "binding energy E_e of polymer–bacterium crosslinks (kBT)"),
                    ("e_a", self.crosslinks.e_a.into(), "activation energy E_a (kBT)"),
                    (
                        "tau_g",
                        self.crosslinks.tau_g.into(),
                        "update interval τ_G (τ0), a whole number of steps; windows at every multiple of τ_G from the start, equilibration included",
                    ),
                    ("r_min", self.crosslinks.r_min.into(), "smallest distance at which a crosslink forms (rc)"),
                    (
                        "r_max",
                        self.crosslinks.r_max.into(),
                        "largest distance at which a crosslink forms (rc), at most 1 + run.skin",
                    ),
                    (
                        "r_break",
                        self.crosslinks.r_break.into(),
                        "R_max (rc): crosslinks longer than this break at the next update; with the confined bond, where its wall reaches wall_energy",
                    ),
                    (
                        "bond",
                        toml::Value::String(match self.crosslinks.bond {
                            CrosslinkBond::Harmonic => "harmonic".into(),
                            CrosslinkBond::Confined => "confined".into(),
                        }),
                        "\"harmonic\" (the paper's: U = K (l − l0)², forced breaks past r_break, which have no reverse) or \"confined\" (ours: plus a wall U_w = ε x², x = (l − wall_from)/(r_break − wall_from), that keeps crosslinks short of r_break but for a weight of about exp(−ε); needs r_min = 0 and r_max = r_break; keeps detailed balance)",
                    ),
                    ("wall_from", self.crosslinks.wall_from.into(), "confined bond: where the wall begins (rc)"),
                    (
                        "wall_energy",
                        self.crosslinks.wall_energy.into(),
                        "confined bond: the wall's energy ε at r_break (kBT)",
                    ),
                    (
                        "scheme",
                        toml::Value::String(match self.crosslinks.scheme {
                            Scheme::Paper => "paper".into(),
                            Scheme::Ssa => "ssa".into(),
                        }),
                        "\"paper\" (fixed events per window, chosen ∝ λ) or \"ssa\" (exact stochastic simulation at rates ν·λ)",
                    ),
                    (
                        "events_per_window",
                        (self.crosslinks.events_per_window as i64).into(),
                        "paper scheme: events per window",
                    ),
                    (
                        "attempt_frequency",
                        self.crosslinks.attempt_frequency.into(),
                        "ssa scheme: attempt frequency ν (per τ0)",
                    ),
                ],
            ),
            (
                "run",
                "Integration, run lengths and output.",
                vec![
                    ("dt", self.run.dt.into(), "time step (τ0)"),
                    (
                        "integrator",
                        toml::Value::String(match self.run.integrator {
                            Integrator::VelocityVerlet => "velocity-verlet".into(),
                            Integrator::Shardlow => "shardlow".into(),
                            Integrator::ShardlowMidpoint => "shardlow-midpoint".into(),
                        }),
                        "\"velocity-verlet\" (Groot–Warren with λ = ½, as LAMMPS pair dpd: the dissipative force sees a velocity half a step old, and T rises with dt: +0.4 % at 0.01, +3 % at 0.04 in the reference fluid) or \"shardlow\" (ours: the thermostat as an exact pairwise Ornstein–Uhlenbeck step of its own before each step, which adds no time-step error to T; pairs with a shell bead keep the force form) or \"shardlow-midpoint\" (the same step between two half drifts, the BAOAB order: g(r) and D keep their dt → 0 values up to dt = 0.05, and T reported from the half-step velocities is 0.5 % low at 0.04; an even bond_substeps splits around the sweep)",
                    ),
                    (
                        "bond_substeps",
                        i64::from(self.run.bond_substeps).into(),
                        "substeps of the bond forces per step (r-RESPA; ours): a K_CL = 300 crosslink widens by 2 % at dt = 0.01 and 5 % at 0.02 under one step, n substeps integrate the bonds on dt/n; 1 = none",
                    ),
                    (
                        "settle",
                        self.run.settle.into(),
                        "before a fresh run (τ0, 0 = none; ours): the fluid settles around the shells with their repulsion at settle_repulsion, so no bead is pushed inside; the clock then starts at 0",
                    ),
                    (
                        "settle_repulsion",
                        self.run.settle_repulsion.into(),
                        "repulsion A shell–solvent and shell–polymer while settling (kBT/rc)",
                    ),
                    ("skin", self.run.skin.into(), "Verlet skin (rc); performance only"),
                    (
                        "equilibration",
                        self.run.equilibration.into(),
                        "equilibration (τ0), crosslink kinetics running; plateau values come from production only",
                    ),
                    ("production", self.run.production.into(), "production (τ0), where the steady state is looked for"),
                    ("thermo_every", self.run.thermo_every.into(), "interval of the CSV time series (τ0)"),
                    ("trajectory_every", self.run.trajectory_every.into(), "interval of trajectory frames (τ0)"),
                    (
                        "checkpoint_every",
                        self.run.checkpoint_every.into(),
                        "interval of checkpoints for `biofilm run --resume` (τ0)",
                    ),
                    ("seed", toml::Value::Integer(self.run.seed as i64), "random seed of everything in the run"),
                    ("threads", (self.run.threads as i64).into(), "worker threads (results do not depend on it)"),
                ],
            ),
        ]
    }

    /// The configuration as TOML with a comment (meaning and unit) on every key.
    pub fn documented_toml(&self) -> String {
        let mut out = String::from(
            "# biofilm configuration. Units: lengths in rc, energies in kBT, times in τ0.\n# Harmonic bonds: U = K (l − l0)². Missing keys take these defaults; unknown keys are errors.\n",
        );
        for (name, about, keys) in self.documented_sections() {
            out.push_str(&format!("\n# {about}\n[{name}]\n"));
            for (k, v, c) in keys {
                out.push_str(&format!("{k} = {v}  # {c}\n"));
            }
        }
        out
    }

    /// The same keys as [`Config::documented_toml`] as a Markdown page: one table per section
    /// with every key's name, type, value here (the default of a preset) and comment.
    pub fn documented_markdown(&self) -> String {
        let mut out = String::from(
            "# Configuration reference\n\n\
             <!-- Generated by `biofilm config --markdown`: do not edit by hand. -->\n\n\
             A run reads one TOML file of the sections below (`biofilm run my.toml`); missing keys take \
             the defaults shown here (those of the `default` preset, which `biofilm config` prints as \
             TOML), unknown keys and bad values are errors that name the key.\n\n\
             Units: lengths in rc, energies in kBT, times in τ0. Harmonic bonds: U = K (l − l0)².\n",
        );
        let cell = |text: &str| text.replace('|', "\\|");
        for (name, about, keys) in self.documented_sections() {
            out.push_str(&format!(
                "\n## `[{name}]`\n\n{about}\n\n| Key | Type | Default | Meaning |\n|---|---|---|---|\n"
            ));
            for (k, v, c) in keys {
                out.push_str(&format!("| `{k}` | {} | `{}` | {} |\n", v.type_str(), cell(&v.to_string()), cell(c)));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_preset_runs_the_papers_kinetics_at_its_composition_in_any_box() {
        let paper = Config::preset("paper").unwrap();
        assert_eq!((paper.crosslinks.scheme, paper.crosslinks.events_per_window), (Scheme::Paper, 1));
        // The accurate settings at the long step, which run on MPI ranks too; the studies'
        // preset keeps the integration they ran with.
        assert_eq!(
            (paper.run.integrator, paper.run.dt, paper.run.bond_substeps),
            (Integrator::ShardlowMidpoint, 0.04, 8)
        );
        let study = Config::preset("study").unwrap();
        assert_eq!(
            (study.run.integrator, study.run.dt, study.run.bond_substeps),
            (Integrator::VelocityVerlet, 0.01, 1)
        );
        assert!(paper.documented_toml().contains("scheme = \"paper\""));
        let fraction = |c: &Config| c.bacteria.count as f64 / c.bx.length.powi(3);
        let shells =
            |c: &Config| (c.bacteria.count * c.bacteria.beads) as f64 / (c.polymers.chains * c.polymers.length) as f64;
        for asked in [12.0, 16.0, 20.0, 30.0, 45.0] {
            let (c, comp) = Config::paper_at_box(asked).unwrap();
            assert!((fraction(&c) / fraction(&paper) - 1.0).abs() < 0.05, "{asked}: {comp:?}");
            assert!((shells(&c) / shells(&paper) - 1.0).abs() <= 0.10, "{asked}: {comp:?}");
            assert_eq!(c.polymers.length, 100);
            assert!((c.bx.length - asked).abs() < 0.15 * asked, "{asked}: {comp:?}");
            assert!(comp.comment().contains(&format!("{} bacteria", c.bacteria.count)));
        }
        let (c, _) = Config::paper_at_box(16.0).unwrap();
        assert_eq!((c.bacteria.count, c.polymers.chains), (9, 4));
        let (c, _) = Config::paper_at_box(45.0).unwrap();
        assert_eq!((c.bacteria.count, c.polymers.chains, c.bx.length), (184, 80, 45.0));
    }

    #[test]
    fn documented_toml_round_trips_and_lists_every_key() {
        for name in PRESETS {
            let c = Config::preset(name).unwrap();
            c.validate().unwrap();
            let text = c.documented_toml();
            assert_eq!(Config::from_toml(&text).unwrap(), c, "{name}");
            // Every key serde knows appears in the documented rendering.
            let plain: toml::Table = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
            let documented: toml::Table = toml::from_str(&text).unwrap();
            for (section, table) in &plain {
                for key in table.as_table().unwrap().keys() {
                    assert!(documented[section].as_table().unwrap().contains_key(key), "{section}.{key} undocumented");
                }
            }
        }
    }

    #[test]
    fn stored_configs_keep_what_their_version_ran() {
        let c = Config::preset("study").unwrap();
        assert_eq!((c.run.integrator, c.run.bond_substeps), (Integrator::VelocityVerlet, 1));
        // As a version before run.integrator, run.bond_substeps, run.settle and
        // crosslinks.bond wrote it (and with a settle of 0, as those versions ran).
        let legacy = ["integrator =", "bond_substeps =", "settle =", "bond ="];
        let older: String = Config { run: Run { settle: 0.0, ..c.run.clone() }, ..c.clone() }
            .documented_toml()
            .lines()
            .filter(|l| !legacy.iter().any(|k| l.starts_with(k)))
            .map(|l| format!("{l}\n"))
            .collect();
        let stored = Config::from_stored_toml(&older).unwrap();
        assert_eq!(stored, Config { run: Run { settle: 0.0, ..c.run.clone() }, ..c.clone() });
        // Read as a user's file, the same text takes today's defaults.
        let today = Config::from_toml(&older).unwrap();
        let changed = today.differences(&stored);
        assert_eq!(
            changed,
            [
                "run.bond_substeps: 8 here, 1 there",
                "run.integrator: \"shardlow-midpoint\" here, \"velocity-verlet\" there",
                "run.settle: 1.0 here, 0.0 there"
            ],
        );
        assert!(stored.differences(&stored).is_empty());
    }

    #[test]
    fn bad_configs_name_the_key() {
        let cases = [
            ("[crosslinks]\ne_aa = 3.0\n", "e_aa"),
            ("[crosslinks]\ne_a = -1.0\n", "crosslinks.e_a"),
            ("[bacteria]\nsticky_fraction = 1.5\n", "bacteria.sticky_fraction"),
            ("[box]\nlength = 8.0\n", "box.length"),
            ("[run]\ndt = 0.0\n", "run.dt"),
            ("[run]\nbond_substeps = 0\n", "run.bond_substeps"),
            ("[crosslinks]\nk = 300.0\n[run]\nbond_substeps = 1\n", "at least 3 at dt = 0.04"),
            // The core's wall at the long step: F_max/w = 400 gives ω·dt = 0.8 > 0.63.
            ("[bacteria]\ncore_strength = 200.0\n", "bacteria.core_strength`: 200; allowed: at most 124.0"),
            ("[bacteria]\ncore_range = 2.5\n", "bacteria.core_range"),
            ("[bacteria]\ncore = \"solid\"\n", "core"),
            (
                "[polymers]\nbond_k = 2000.0\n[run]\nintegrator = \"velocity-verlet\"\ndt = 0.01\nbond_substeps = 1\nskin = 0.3\n",
                "K_p = 2000",
            ),
            ("[run]\nintegrator = \"leapfrog\"\n", "integrator"),
            ("[crosslinks]\ntau_g = 0.015\n", "crosslinks.tau_g"),
            ("[crosslinks]\nscheme = \"fast\"\n", "scheme"),
            ("[crosslinks]\nr_max = 2.0\n", "crosslinks.r_max"),
            ("[crosslinks]\nbond = \"confined\"\nr_max = 0.9\n", "crosslinks.r_max"),
            ("[crosslinks]\nbond = \"confined\"\nr_min = 0.1\n", "crosslinks.r_min"),
            ("[crosslinks]\nbond = \"confined\"\nwall_from = 1.0\n", "crosslinks.wall_from"),
            ("[crosslinks]\nbond = \"confined\"\nwall_energy = 0.0\n", "crosslinks.wall_energy"),
            ("[crosslinks]\nbond = \"fene\"\n", "bond"),
            ("[boxx]\nlength = 8.0\n", "boxx"),
        ];
        for (text, key) in cases {
            let e = Config::from_toml(text).unwrap_err().to_string();
            assert!(e.contains(key), "error for {text:?} does not name {key}: {e}");
        }
    }

    #[test]
    fn overrides_set_one_key_and_name_bad_ones() {
        let c = Config::default();
        let o = c.with_override("bacteria.sticky_fraction", &toml::Value::Float(0.5)).unwrap();
        assert_eq!(o.bacteria.sticky_fraction, 0.5);
        assert_eq!(Config { bacteria: c.bacteria.clone(), ..o.clone() }, c, "only that key changes");
        let k = c.with_override("crosslinks.k", &toml::Value::Integer(300)).unwrap();
        assert_eq!(k.crosslinks.k, 300.0);
        let s = c.with_override("crosslinks.scheme", &toml::Value::String("paper".into())).unwrap();
        assert_eq!(s.crosslinks.scheme, Scheme::Paper);
        for (key, value, named) in [
            ("bacteria.stiky_fraction", toml::Value::Float(0.5), "bacteria.stiky_fraction"),
            ("sticky_fraction", toml::Value::Float(0.5), "sticky_fraction"),
            ("bacteria.sticky_fraction", toml::Value::Float(1.5), "bacteria.sticky_fraction"),
            ("bacteria.count", toml::Value::Float(2.5), "bacteria.count"),
            ("crosslinks.scheme", toml::Value::String("fast".into()), "crosslinks.scheme"),
        ] {
            let e = c.with_override(key, &value).unwrap_err().to_string();
            assert!(e.contains(named), "{key} = {value}: {e}");
        }
    }
}
