//! The periodic simulation box: the one place that knows about minimum images and wrapping.
//!
//! Every distance between two particles in the engine goes through [`PeriodicBox::minimum_image`],
//! and every wrap of a position back into the box goes through [`PeriodicBox::wrap`]. A
//! Lees–Edwards shift (sheared boundaries) therefore only has to be added here.

use crate::error::EngineError;
use serde::{Deserialize, Serialize};

/// An orthorhombic periodic box `[0, Lx) × [0, Ly) × [0, Lz)` (lengths in rc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeriodicBox {
    lengths: [f64; 3],
    inverse: [f64; 3],
}

impl PeriodicBox {
    /// A box with edge lengths `lengths`; each must be finite and at least `min_length`
    /// (the interaction range, twice the cutoff, so that a particle never meets two images of
    /// another one).
    pub fn new(lengths: [f64; 3], min_length: f64) -> Result<Self, EngineError> {
        for (axis, &l) in lengths.iter().enumerate() {
            if !l.is_finite() || l < min_length {
                return Err(EngineError::invalid(
                    ["box.lx", "box.ly", "box.lz"][axis],
                    l,
                    format!("a finite length of at least {min_length} (twice the cutoff)"),
                ));
            }
        }
        Ok(Self { lengths, inverse: lengths.map(|l| 1.0 / l) })
    }

    /// A cubic box of edge `l`.
    pub fn cubic(l: f64, min_length: f64) -> Result<Self, EngineError> {
        Self::new([l, l, l], min_length)
    }

    /// Edge lengths.
    #[inline]
    pub fn lengths(&self) -> [f64; 3] {
        self.lengths
    }

    /// Box volume.
    pub fn volume(&self) -> f64 {
        self.lengths.iter().product()
    }

    /// The shortest periodic image of the separation `d = r_i − r_j`.
    ///
    /// Valid for |d_k| < 1.5 L_k, which holds for positions that are wrapped at every
    /// neighbour-list rebuild and move less than half a skin in between.
    #[inline(always)]
    pub fn minimum_image(&self, mut d: [f64; 3]) -> [f64; 3] {
        // d − L·round(d/L), with round-to-nearest done by adding and subtracting 1.5·2^52
        // (exact for |d/L| < 2^51; no branch, and it vectorises). The product L·n is exact for
        // the integers n that occur, so the result equals the subtraction of whole box lengths.
        const ROUND: f64 = 6_755_399_441_055_744.0;
        for k in 0..3 {
            let n = (d[k] * self.inverse[k] + ROUND) - ROUND;
            d[k] -= n * self.lengths[k];
        }
        d
    }

    /// Moves `r` into the box and updates its image counts so that `r + image·L` (the
    /// unwrapped position) is unchanged.
    #[inline]
    pub fn wrap(&self, r: &mut [f64; 3], image: &mut [i32; 3]) {
        for k in 0..3 {
            let shift = (r[k] * self.inverse[k]).floor();
            if shift != 0.0 {
                r[k] -= shift * self.lengths[k];
                image[k] += shift as i32;
                // Round-off can leave r exactly at L.
                if r[k] >= self.lengths[k] {
                    r[k] -= self.lengths[k];
                    image[k] += 1;
                }
            }
        }
    }

    /// The unwrapped position `r + image·L`.
    #[inline]
    pub fn unwrap(&self, r: [f64; 3], image: [i32; 3]) -> [f64; 3] {
        std::array::from_fn(|k| r[k] + image[k] as f64 * self.lengths[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn rejects_short_box() {
        let e = PeriodicBox::cubic(1.5, 2.0).unwrap_err();
        assert!(e.to_string().contains("box.lx"), "{e}");
    }

    proptest! {
        #[test]
        fn wrap_keeps_unwrapped_position(x in -100.0f64..100.0, y in -100.0f64..100.0, z in -100.0f64..100.0) {
            let b = PeriodicBox::new([5.0, 7.0, 3.0], 2.0).unwrap();
            let mut r = [x, y, z];
            let mut img = [0; 3];
            b.wrap(&mut r, &mut img);
            for k in 0..3 {
                prop_assert!(r[k] >= 0.0 && r[k] < b.lengths()[k]);
            }
            let u = b.unwrap(r, img);
            for k in 0..3 {
                prop_assert!((u[k] - [x, y, z][k]).abs() < 1e-9);
            }
        }

        #[test]
        fn minimum_image_is_shortest(d in prop::array::uniform3(-7.0f64..7.0)) {
            let b = PeriodicBox::new([5.0, 7.0, 6.0], 2.0).unwrap();
            let m = b.minimum_image(d);
            for k in 0..3 {
                let l = b.lengths()[k];
                prop_assert!(m[k].abs() <= 0.5 * l + 1e-12);
                let n = (d[k] - m[k]) / l;
                prop_assert!((n - n.round()).abs() < 1e-9);
            }
        }
    }
}
