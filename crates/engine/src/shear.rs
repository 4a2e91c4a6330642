//! The strain protocols of the Lees–Edwards boundaries: none, steady shear, oscillatory
//! strain. The box holds the offset and velocity jump of one instant
//! ([`crate::PeriodicBox::set_shear`]); a protocol says what they are at every time.

use crate::error::EngineError;
use serde::{Deserialize, Serialize};

/// A strain protocol γ(t) for the Lees–Edwards boundaries (times in τ0, strain = x offset of the
/// image one period up in z divided by Lz).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shear {
    /// No shear.
    #[default]
    None,
    /// Steady shear γ(t) = γ̇ (t − start) for t ≥ start (0 before).
    Steady {
        /// Shear rate γ̇ (1/τ0).
        rate: f64,
        /// Time at which the shear starts (τ0).
        start: f64,
    },
    /// Oscillatory strain γ(t) = γ0 sin(ω (t − start)) for t ≥ start (0 before).
    Oscillatory {
        /// Strain amplitude γ0.
        amplitude: f64,
        /// Angular frequency ω (1/τ0).
        omega: f64,
        /// Time at which the oscillation starts (τ0).
        start: f64,
    },
}

impl Shear {
    /// Strain γ(t) and strain rate γ̇(t) at time `t`.
    pub fn at(&self, t: f64) -> (f64, f64) {
        match *self {
            Shear::None => (0.0, 0.0),
            Shear::Steady { start, .. } | Shear::Oscillatory { start, .. } if t < start => (0.0, 0.0),
            Shear::Steady { rate, start } => (rate * (t - start), rate),
            Shear::Oscillatory { amplitude, omega, start } => {
                let (s, c) = (omega * (t - start)).sin_cos();
                (amplitude * s, amplitude * omega * c)
            }
        }
    }

    /// Checks every parameter, naming the first bad one.
    pub(crate) fn validate(&self) -> Result<(), EngineError> {
        let finite = |name: &str, x: f64| {
            if x.is_finite() { Ok(()) } else { Err(EngineError::invalid(name, x, "a finite number")) }
        };
        match *self {
            Shear::None => Ok(()),
            Shear::Steady { rate, start } => finite("shear.rate", rate).and(finite("shear.start", start)),
            Shear::Oscillatory { amplitude, omega, start } => {
                finite("shear.amplitude", amplitude)?;
                finite("shear.start", start)?;
                if !(omega > 0.0 && omega.is_finite()) {
                    return Err(EngineError::invalid("shear.omega", omega, "a positive finite angular frequency"));
                }
                Ok(())
            }
        }
    }
}
