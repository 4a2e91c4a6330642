//! Which SIMD paths the kernels may take on this CPU: detected once, at run time.
//!
//! Every SIMD path gives bit-for-bit the results of the portable code (each has a test that
//! checks it), so the choice changes speed only. `BIOFILM_SIMD=avx2` or `BIOFILM_SIMD=portable`
//! caps the choice (for benchmarks that compare the paths in one binary); `avx512` or no value is
//! the widest path the CPU has, and any other value is reported on stderr and treated so.

use std::sync::OnceLock;

/// The widest instruction set the kernels use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Simd {
    /// Plain Rust, whatever the compiler makes of it for the baseline target.
    Portable,
    /// AVX2 (256-bit integer lanes for the pair noise).
    Avx2,
    /// AVX-512 F, VL and DQ with BMI2 and POPCNT (masked gathers, compresses, 8 f64 lanes).
    Avx512,
}

/// The SIMD level detected on this CPU, capped by `BIOFILM_SIMD` if it is set.
pub fn simd() -> Simd {
    static LEVEL: OnceLock<Simd> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        let cap = match std::env::var("BIOFILM_SIMD").as_deref() {
            Ok("portable") => Simd::Portable,
            Ok("avx2") => Simd::Avx2,
            Ok("avx512") | Err(std::env::VarError::NotPresent) => Simd::Avx512,
            Ok(other) => {
                eprintln!(
                    "warning: BIOFILM_SIMD = {other:?} is not one of portable, avx2, avx512; \
                     using the widest path this CPU has"
                );
                Simd::Avx512
            }
            Err(std::env::VarError::NotUnicode(v)) => {
                eprintln!("warning: BIOFILM_SIMD = {v:?} is not one of portable, avx2, avx512; using the widest path");
                Simd::Avx512
            }
        };
        detected().min(cap)
    })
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
    } else if std::is_x86_feature_detected!("avx2") {
        Simd::Avx2
    } else {
        Simd::Portable
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub(crate) fn detected() -> Simd {
    Simd::Portable
}
