//! Which SIMD paths the kernels may take on this CPU: detected once, at run time.
//!
//! Every SIMD path gives bit-for-bit the results of the portable code (each has a test that
//! checks it), so the choice changes speed only. Which path is fastest depends on the CPU's
//! generation, not only on its flags (512-bit gathers and the AVX-512 frequency licence cost more
//! on some), so each simulation times the paths on its own system when it starts and keeps the
//! fastest ([`Kernels`]). `BIOFILM_SIMD=avx512`, `avx2` or `portable` fixes the path instead
//! (capped at what the CPU has; for benchmarks that compare the paths in one binary); any other
//! value is reported on stderr and ignored.

use serde::Serialize;
use std::sync::OnceLock;

/// The widest instruction set the kernels use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Simd {
    /// Plain Rust, whatever the compiler makes of it for the baseline target.
    Portable,
    /// AVX2 and POPCNT (4 f64 lanes: gathers, and permutations from a table where AVX-512
    /// compresses).
    Avx2,
    /// AVX-512 F, VL and DQ with BMI2 and POPCNT (masked gathers, compresses, 8 f64 lanes).
    Avx512,
}

/// The path `BIOFILM_SIMD` fixes, capped at what the CPU has; None when it is unset (or not
/// one of the names, which is reported once on stderr).
pub fn forced() -> Option<Simd> {
    static FORCED: OnceLock<Option<Simd>> = OnceLock::new();
    *FORCED.get_or_init(|| {
        let level = match std::env::var("BIOFILM_SIMD") {
            Ok(v) if v == "portable" => Some(Simd::Portable),
            Ok(v) if v == "avx2" => Some(Simd::Avx2),
            Ok(v) if v == "avx512" => Some(Simd::Avx512),
            Err(std::env::VarError::NotPresent) => None,
            Ok(v) => {
                eprintln!("warning: BIOFILM_SIMD = {v:?} is not one of portable, avx2, avx512; ignored");
                None
            }
            Err(std::env::VarError::NotUnicode(v)) => {
                eprintln!("warning: BIOFILM_SIMD = {v:?} is not one of portable, avx2, avx512; ignored");
                None
            }
        };
        level.map(|l| l.min(detected()))
    })
}

/// The path for code that does not time its choice: the one `BIOFILM_SIMD` fixes, else the
/// widest the CPU has.
pub fn simd() -> Simd {
    forced().unwrap_or_else(detected)
}

/// The paths this CPU has, narrowest first.
pub fn available() -> Vec<Simd> {
    [Simd::Portable, Simd::Avx2, Simd::Avx512].into_iter().filter(|&l| l <= detected()).collect()
}

/// How the paths of a simulation were chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    /// Timed on the simulation's own system when it started (the fastest kept).
    Measured,
    /// Fixed by `BIOFILM_SIMD`.
    Environment,
}

/// The SIMD paths one simulation runs its pair kernel and its neighbour-list build on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Kernels {
    /// The DPD pair kernel's path.
    pub pair: Simd,
    /// The neighbour-list build's path.
    pub neighbour: Simd,
    /// How they were chosen.
    pub choice: Choice,
    /// Seconds per call of each pair path timed (narrowest first), empty when not measured.
    pub pair_s: Vec<(Simd, f64)>,
    /// Seconds per call of each neighbour-list path timed, empty when not measured.
    pub neighbour_s: Vec<(Simd, f64)>,
}

#[cfg(target_arch = "x86_64")]
pub(crate) fn detected() -> Simd {
    if std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("bmi2")
        && std::is_x86_feature_detected!("popcnt")
    {
        Simd::Avx512
    } else if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("popcnt") {
        Simd::Avx2
    } else {
        Simd::Portable
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub(crate) fn detected() -> Simd {
    Simd::Portable
}

impl Kernels {
    /// The paths the CPU flags (or `BIOFILM_SIMD`) give, before any timing.
    pub(crate) fn detected() -> Self {
        Kernels {
            pair: simd(),
            neighbour: simd(),
            choice: if forced().is_some() { Choice::Environment } else { Choice::Measured },
            pair_s: Vec::new(),
            neighbour_s: Vec::new(),
        }
    }

    /// Keeps the fastest of the timed pair paths and neighbour-build paths (portable if none
    /// was timed), with the timings.
    pub(crate) fn keep_fastest(&mut self, pair_s: Vec<(Simd, f64)>, neighbour_s: Vec<(Simd, f64)>) {
        self.pair = fastest(&pair_s).unwrap_or(Simd::Portable);
        self.neighbour = fastest(&neighbour_s).unwrap_or(Simd::Portable);
        self.pair_s = pair_s;
        self.neighbour_s = neighbour_s;
    }
}

/// The shortest of three timed calls of `f` (s), for choosing a kernel path.
pub(crate) fn best_of_three(f: &mut dyn FnMut()) -> f64 {
    (0..3)
        .map(|_| {
            let t = std::time::Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The path with the shortest time, if any was timed.
fn fastest(times: &[(Simd, f64)]) -> Option<Simd> {
    times.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map(|t| t.0)
}
