//! Excluded-volume cores of rigid bodies: a capsule fixed in a body's frame that pushes every
//! particle that is not a member of the body out of it, with the opposite force and its torque
//! on the body.
//!
//! A body made of a shell of soft beads is a semi-permeable membrane: under a fluid at positive
//! pressure, particles squeeze between its beads and stay inside. A [`Core`] closes it. For a
//! particle at distance d from the capsule's axis segment (radius R), with the penetration
//! δ = R − d > 0, the force along the outward normal and the energy are (kBT, rc)
//!
//! ```text
//! F(δ) = F_max · min(δ / w, 1),    U(δ) = F_max δ² / (2 w)  for δ ≤ w,  F_max (δ − w/2) beyond,
//! ```
//!
//! a linear ramp of stiffness k = F_max / w over the range w below the surface and a constant
//! push deeper in: a particle anywhere inside is driven out through the surface, never held in
//! a pocket, and the force stays bounded, so a particle placed deep inside does not blow the
//! integration up. Outside the capsule (d ≥ R) the core exerts nothing.
//!
//! The body takes −F at the nearest point of its axis ([`crate::core_grid`] finds the particles
//! near each core and applies the law).

use crate::error::EngineError;
use serde::{Deserialize, Serialize};

type Vec3 = [f64; 3];

/// The excluded-volume core of one body: a capsule (axis segment and radius) in the body frame
/// and the wall law that keeps other particles out of it (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Core {
    /// The ends of the axis segment relative to the centre of mass, in the body frame (rc).
    pub ends: [Vec3; 2],
    /// Radius R of the capsule (rc): the wall acts at distances below it from the segment.
    pub radius: f64,
    /// Range w over which the force rises from 0 at the surface to its full strength (rc).
    pub range: f64,
    /// Full strength F_max of the push (kBT/rc), reached at depth w and kept deeper in.
    pub strength: f64,
}

impl Core {
    /// A core, checked: finite ends, a positive radius, a range in (0, radius] and a positive
    /// finite strength (`field` names it in errors).
    pub fn new(ends: [Vec3; 2], radius: f64, range: f64, strength: f64) -> Result<Self, EngineError> {
        let core = Self { ends, radius, range, strength };
        core.check("core")?;
        Ok(core)
    }

    /// Checks a core read back from plain data; `field` names it in errors.
    pub(crate) fn check(&self, field: &str) -> Result<(), EngineError> {
        if !self.ends.iter().flatten().all(|x| x.is_finite()) {
            return Err(EngineError::invalid(
                format!("{field}.ends"),
                format!("{:?}", self.ends),
                "finite coordinates",
            ));
        }
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return Err(EngineError::invalid(format!("{field}.radius"), self.radius, "a positive finite radius (rc)"));
        }
        if !(self.range > 0.0 && self.range <= self.radius) {
            return Err(EngineError::invalid(
                format!("{field}.range"),
                self.range,
                format!("a range in (0, radius = {}] (rc)", self.radius),
            ));
        }
        if !(self.strength > 0.0 && self.strength.is_finite()) {
            return Err(EngineError::invalid(
                format!("{field}.strength"),
                self.strength,
                "a positive finite force (kBT/rc)",
            ));
        }
        Ok(())
    }

    /// The stiffness k = F_max / w of the ramp (kBT/rc²): a particle of mass m pressed into
    /// the wall oscillates at ω = √(k/m), which the time step must resolve.
    pub fn stiffness(&self) -> f64 {
        self.strength / self.range
    }

    /// The outward force magnitude and the energy at penetration depth `delta` > 0.
    #[inline]
    pub(crate) fn push(&self, delta: f64) -> (f64, f64) {
        if delta <= self.range {
            (self.strength * delta / self.range, 0.5 * self.strength * delta * delta / self.range)
        } else {
            (self.strength, self.strength * (delta - 0.5 * self.range))
        }
    }
}
