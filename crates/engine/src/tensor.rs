//! A symmetric 3×3 tensor, the shape of virials and pressure tensors.

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Mul, Neg, Sub};

/// Symmetric 3×3 tensor stored as (xx, yy, zz, xy, xz, yz).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sym3(pub [f64; 6]);

impl Sym3 {
    /// Adds s · (d ⊗ d), the virial of a central force of magnitude s·|d| along d.
    #[inline(always)]
    pub fn add_outer(&mut self, d: [f64; 3], s: f64) {
        let t = &mut self.0;
        t[0] += s * d[0] * d[0];
        t[1] += s * d[1] * d[1];
        t[2] += s * d[2] * d[2];
        t[3] += s * d[0] * d[1];
        t[4] += s * d[0] * d[2];
        t[5] += s * d[1] * d[2];
    }

    /// Adds the symmetrised outer product ½ (a ⊗ b + b ⊗ a).
    #[inline]
    pub fn add_sym_outer(&mut self, a: [f64; 3], b: [f64; 3]) {
        let t = &mut self.0;
        t[0] += a[0] * b[0];
        t[1] += a[1] * b[1];
        t[2] += a[2] * b[2];
        t[3] += 0.5 * (a[0] * b[1] + a[1] * b[0]);
        t[4] += 0.5 * (a[0] * b[2] + a[2] * b[0]);
        t[5] += 0.5 * (a[1] * b[2] + a[2] * b[1]);
    }

    /// Trace.
    pub fn trace(&self) -> f64 {
        self.0[0] + self.0[1] + self.0[2]
    }

    /// Component (a, b) with a, b in 0..3.
    pub fn get(&self, a: usize, b: usize) -> f64 {
        const IDX: [[usize; 3]; 3] = [[0, 3, 4], [3, 1, 5], [4, 5, 2]];
        self.0[IDX[a][b]]
    }
}

impl AddAssign for Sym3 {
    fn add_assign(&mut self, o: Self) {
        for k in 0..6 {
            self.0[k] += o.0[k];
        }
    }
}

impl Add for Sym3 {
    type Output = Self;
    fn add(mut self, o: Self) -> Self {
        self += o;
        self
    }
}

impl Sub for Sym3 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self + (-o)
    }
}

impl Neg for Sym3 {
    type Output = Self;
    fn neg(self) -> Self {
        Sym3(self.0.map(|x| -x))
    }
}

impl Mul<f64> for Sym3 {
    type Output = Self;
    fn mul(self, s: f64) -> Self {
        Sym3(self.0.map(|x| x * s))
    }
}
