//! The periodic simulation box: the one place that knows about minimum images and wrapping,
//! including the Lees–Edwards boundaries of a sheared box.
//!
//! Every distance between two particles in the engine goes through [`PeriodicBox::minimum_image`],
//! and every wrap of a position back into the box goes through [`PeriodicBox::wrap`].
//!
//! Lees–Edwards (Lees & Edwards, J. Phys. C 5, 1921 (1972)): flow along x, gradient along z.
//! The periodic image of the box one period up in z, at `r + (δ, 0, Lz)`, is displaced by the
//! strain offset δ = γ·Lz along x and moves with the velocity jump u = γ̇·Lz along x. The image
//! lattice is therefore that of a triclinic box with tilt δ: an image `n = (nx, ny, nz)` sits at
//! `r + (nx Lx + nz δ, ny Ly, nz Lz)` and moves with `v + (nz u, 0, 0)`. The streaming velocity
//! that goes with it is the linear profile `u_x(z) = γ̇ (z − Lz/2)`, which is continuous across
//! the boundary. Without shear (δ = u = 0) everything reduces to the plain orthorhombic box.

use crate::error::EngineError;
use serde::{Deserialize, Serialize};

/// An orthorhombic periodic box `[0, Lx) × [0, Ly) × [0, Lz)` (lengths in rc) with optional
/// Lees–Edwards boundaries in z (flow along x).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeriodicBox {
    lengths: [f64; 3],
    inverse: [f64; 3],
    /// x offset δ of the image one period up in z, reduced to [0, Lx).
    #[serde(default)]
    offset: f64,
    /// x velocity u of the image one period up in z relative to the box.
    #[serde(default)]
    shear_velocity: f64,
}

/// Round-to-nearest of `x` for |x| < 2^51 by adding and subtracting 1.5·2^52 (no branch, and
/// it vectorises).
#[inline(always)]
fn round(x: f64) -> f64 {
    const ROUND: f64 = 6_755_399_441_055_744.0;
    (x + ROUND) - ROUND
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
        Ok(Self { lengths, inverse: lengths.map(|l| 1.0 / l), offset: 0.0, shear_velocity: 0.0 })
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

    /// Sets the Lees–Edwards state from the strain γ (offset δ = γ Lz, reduced modulo Lx) and
    /// the strain rate γ̇ (velocity jump u = γ̇ Lz).
    pub fn set_shear(&mut self, strain: f64, rate: f64) {
        let [lx, _, lz] = self.lengths;
        let d = strain * lz;
        self.offset = d - lx * (d / lx).floor();
        if self.offset >= lx {
            self.offset -= lx;
        }
        self.shear_velocity = rate * lz;
    }

    /// Sets the Lees–Edwards offset δ and velocity jump u as they were read back from
    /// [`Self::shear_offset`] and [`Self::shear_velocity`] (a snapshot restores the very bits;
    /// recomputing them from a strain could round differently). δ must lie in [0, Lx).
    pub fn set_shear_state(&mut self, offset: f64, velocity: f64) -> Result<(), EngineError> {
        if !(offset >= 0.0 && offset < self.lengths[0]) {
            return Err(EngineError::invalid(
                "box.shear_offset",
                offset,
                format!("a value in [0, Lx = {})", self.lengths[0]),
            ));
        }
        if !velocity.is_finite() {
            return Err(EngineError::invalid("box.shear_velocity", velocity, "a finite velocity"));
        }
        self.offset = offset;
        self.shear_velocity = velocity;
        Ok(())
    }

    /// The x offset δ of the image one period up in z, in [0, Lx).
    #[inline]
    pub fn shear_offset(&self) -> f64 {
        self.offset
    }

    /// The x velocity jump u = γ̇ Lz of the image one period up in z.
    #[inline]
    pub fn shear_velocity(&self) -> f64 {
        self.shear_velocity
    }

    /// Whether the boundaries are sheared (offset or velocity jump not zero).
    #[inline]
    pub fn is_sheared(&self) -> bool {
        self.offset != 0.0 || self.shear_velocity != 0.0
    }

    /// The streaming velocity along x at height `z` (unwrapped heights allowed):
    /// γ̇ (z − Lz/2).
    #[inline]
    pub fn streaming_velocity(&self, z: f64) -> f64 {
        self.shear_velocity * (z * self.inverse[2] - 0.5)
    }

    /// The shortest periodic image of the separation `d = r_i − r_j`, together with the image
    /// count nz along z of the image of j that it uses (as a float): the relative velocity of
    /// that image pair is `v_i − v_j − (nz u, 0, 0)`.
    ///
    /// Valid for |d_k| < 1.5 L_k, which holds for positions that are wrapped at every
    /// neighbour-list rebuild and move less than half a skin in between.
    #[inline(always)]
    pub fn minimum_image_with_count(&self, mut d: [f64; 3]) -> ([f64; 3], f64) {
        // d − L·round(d/L); the product L·n is exact for the integers n that occur, so the
        // result equals the subtraction of whole box lengths. z first: crossing the sheared
        // boundary shifts x by the offset, and x is then reduced.
        let nz = round(d[2] * self.inverse[2]);
        d[2] -= nz * self.lengths[2];
        d[0] -= nz * self.offset;
        for k in 0..2 {
            let n = round(d[k] * self.inverse[k]);
            d[k] -= n * self.lengths[k];
        }
        (d, nz)
    }

    /// [`Self::minimum_image_with_count`] of eight separations at once, in AVX-512 lanes: the
    /// same operations in the same order, so the same bits.
    ///
    /// # Safety
    /// Called from code not compiled for AVX-512 F, the CPU must support it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub fn minimum_image_with_count_x8(
        &self,
        d: [std::arch::x86_64::__m512d; 3],
    ) -> ([std::arch::x86_64::__m512d; 3], std::arch::x86_64::__m512d) {
        use std::arch::x86_64::*;
        let round = _mm512_set1_pd(6_755_399_441_055_744.0);
        let round = |x| _mm512_sub_pd(_mm512_add_pd(x, round), round);
        let [mut dx, mut dy, mut dz] = d;
        let nz = round(_mm512_mul_pd(dz, _mm512_set1_pd(self.inverse[2])));
        dz = _mm512_sub_pd(dz, _mm512_mul_pd(nz, _mm512_set1_pd(self.lengths[2])));
        dx = _mm512_sub_pd(dx, _mm512_mul_pd(nz, _mm512_set1_pd(self.offset)));
        let nx = round(_mm512_mul_pd(dx, _mm512_set1_pd(self.inverse[0])));
        dx = _mm512_sub_pd(dx, _mm512_mul_pd(nx, _mm512_set1_pd(self.lengths[0])));
        let ny = round(_mm512_mul_pd(dy, _mm512_set1_pd(self.inverse[1])));
        dy = _mm512_sub_pd(dy, _mm512_mul_pd(ny, _mm512_set1_pd(self.lengths[1])));
        ([dx, dy, dz], nz)
    }

    /// [`Self::minimum_image_with_count`] of four separations at once, in AVX lanes: the same
    /// operations in the same order, so the same bits.
    ///
    /// # Safety
    /// Called from code not compiled for AVX, the CPU must support it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub fn minimum_image_with_count_x4(
        &self,
        d: [std::arch::x86_64::__m256d; 3],
    ) -> ([std::arch::x86_64::__m256d; 3], std::arch::x86_64::__m256d) {
        use std::arch::x86_64::*;
        let round = _mm256_set1_pd(6_755_399_441_055_744.0);
        let round = |x| _mm256_sub_pd(_mm256_add_pd(x, round), round);
        let [mut dx, mut dy, mut dz] = d;
        let nz = round(_mm256_mul_pd(dz, _mm256_set1_pd(self.inverse[2])));
        dz = _mm256_sub_pd(dz, _mm256_mul_pd(nz, _mm256_set1_pd(self.lengths[2])));
        dx = _mm256_sub_pd(dx, _mm256_mul_pd(nz, _mm256_set1_pd(self.offset)));
        let nx = round(_mm256_mul_pd(dx, _mm256_set1_pd(self.inverse[0])));
        dx = _mm256_sub_pd(dx, _mm256_mul_pd(nx, _mm256_set1_pd(self.lengths[0])));
        let ny = round(_mm256_mul_pd(dy, _mm256_set1_pd(self.inverse[1])));
        dy = _mm256_sub_pd(dy, _mm256_mul_pd(ny, _mm256_set1_pd(self.lengths[1])));
        ([dx, dy, dz], nz)
    }

    /// The shortest periodic image of the separation `d = r_i − r_j`; see
    /// [`Self::minimum_image_with_count`].
    #[inline(always)]
    pub fn minimum_image(&self, d: [f64; 3]) -> [f64; 3] {
        self.minimum_image_with_count(d).0
    }

    /// The image of the point `r` inside the box (z first, with the Lees–Edwards shift of x,
    /// then x and y), for a look-up by position; [`Self::wrap`] also keeps the image counts.
    #[inline]
    pub fn wrapped(&self, mut r: [f64; 3]) -> [f64; 3] {
        let mut sz = (r[2] * self.inverse[2]).floor();
        r[2] -= sz * self.lengths[2];
        // Round-off can leave r exactly at L.
        if r[2] >= self.lengths[2] {
            r[2] -= self.lengths[2];
            sz += 1.0;
        }
        r[0] -= sz * self.offset;
        for k in 0..3 {
            if k < 2 {
                r[k] -= (r[k] * self.inverse[k]).floor() * self.lengths[k];
                if r[k] >= self.lengths[k] {
                    r[k] -= self.lengths[k];
                }
            }
            r[k] = r[k].max(0.0);
        }
        r
    }

    /// Moves `r` into the box and updates its image counts so that the unwrapped position
    /// ([`Self::unwrap`]) is unchanged; a crossing of the sheared boundary also changes the
    /// velocity `v` by the velocity jump, so that it is the velocity in the box's frame.
    #[inline]
    pub fn wrap(&self, r: &mut [f64; 3], image: &mut [i32; 3], v: &mut [f64; 3]) {
        let sz = (r[2] * self.inverse[2]).floor();
        if sz != 0.0 {
            r[2] -= sz * self.lengths[2];
            image[2] += sz as i32;
            r[0] -= sz * self.offset;
            v[0] -= sz * self.shear_velocity;
            // Round-off can leave r exactly at L.
            if r[2] >= self.lengths[2] {
                r[2] -= self.lengths[2];
                image[2] += 1;
                r[0] -= self.offset;
                v[0] -= self.shear_velocity;
            }
        }
        for k in 0..2 {
            let shift = (r[k] * self.inverse[k]).floor();
            if shift != 0.0 {
                r[k] -= shift * self.lengths[k];
                image[k] += shift as i32;
                if r[k] >= self.lengths[k] {
                    r[k] -= self.lengths[k];
                    image[k] += 1;
                }
            }
        }
    }

    /// How far the image `image` of the box is displaced: `(nx Lx + nz δ, ny Ly, nz Lz)`.
    #[inline]
    pub fn image_displacement(&self, image: [i32; 3]) -> [f64; 3] {
        let n = image.map(|i| i as f64);
        [n[0] * self.lengths[0] + n[2] * self.offset, n[1] * self.lengths[1], n[2] * self.lengths[2]]
    }

    /// The x velocity of the image `image` of the box relative to the box: nz u.
    #[inline]
    pub fn image_velocity(&self, image: [i32; 3]) -> f64 {
        image[2] as f64 * self.shear_velocity
    }

    /// The unwrapped position `r` + [`Self::image_displacement`]`(image)`: under shear, the
    /// geometry at the current offset (relative positions within a molecule are right; it is
    /// not a continuous trajectory, which would also carry the affine flow).
    #[inline]
    pub fn unwrap(&self, r: [f64; 3], image: [i32; 3]) -> [f64; 3] {
        let s = self.image_displacement(image);
        std::array::from_fn(|k| r[k] + s[k])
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
        fn wrap_keeps_unwrapped_position(
            x in -100.0f64..100.0, y in -100.0f64..100.0, z in -100.0f64..100.0,
            strain in -3.0f64..3.0, rate in -1.0f64..1.0,
        ) {
            let mut b = PeriodicBox::new([5.0, 7.0, 3.0], 2.0).unwrap();
            b.set_shear(strain, rate);
            let mut r = [x, y, z];
            let mut img = [0; 3];
            let mut v = [0.3, -0.1, 0.2];
            b.wrap(&mut r, &mut img, &mut v);
            for k in 0..3 {
                prop_assert!(r[k] >= 0.0 && r[k] < b.lengths()[k]);
            }
            let u = b.unwrap(r, img);
            for k in 0..3 {
                prop_assert!((u[k] - [x, y, z][k]).abs() < 1e-9);
            }
            // The velocity in the frame of the image it came from is unchanged.
            prop_assert!((v[0] + b.image_velocity(img) - 0.3).abs() < 1e-12);
            prop_assert!(v[1] == -0.1 && v[2] == 0.2);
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

        /// With a Lees–Edwards offset, the minimum image differs from d by a vector of the
        /// sheared image lattice, has every component within half a box, and is the image that
        /// a brute-force search over nearby lattice vectors finds whenever one lies closer than
        /// a quarter of the shortest edge (all pair interactions are that short).
        #[test]
        fn minimum_image_with_offset(
            d in prop::array::uniform3(-9.0f64..9.0),
            strain in -5.0f64..5.0,
        ) {
            let mut b = PeriodicBox::new([5.0, 7.0, 6.0], 2.0).unwrap();
            b.set_shear(strain, 0.7);
            prop_assert!(b.shear_offset() >= 0.0 && b.shear_offset() < 5.0);
            let (m, nz) = b.minimum_image_with_count(d);
            let l = b.lengths();
            for k in 0..3 {
                prop_assert!(m[k].abs() <= 0.5 * l[k] + 1e-12);
            }
            let n = [(d[0] - m[0] - nz * b.shear_offset()) / l[0], (d[1] - m[1]) / l[1], (d[2] - m[2]) / l[2]];
            for k in 0..3 {
                prop_assert!((n[k] - n[k].round()).abs() < 1e-9, "{:?}", n);
            }
            prop_assert!((n[2] - nz).abs() < 1e-9);
            let m2: f64 = m.iter().map(|x| x * x).sum();
            for nx in -3..=3 {
                for ny in -2..=2 {
                    for nzz in -2..=2 {
                        let s = b.image_displacement([nx, ny, nzz]);
                        let e: Vec<f64> = (0..3).map(|k| d[k] - s[k]).collect();
                        let e2: f64 = e.iter().map(|x| x * x).sum();
                        if e2 < (0.25 * 5.0f64).powi(2) {
                            prop_assert!((e2 - m2).abs() < 1e-9, "{:?} vs {:?}", e, m);
                        }
                    }
                }
            }
        }
    }
}
