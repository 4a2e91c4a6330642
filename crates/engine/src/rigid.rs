//! Rigid bodies made of beads, integrated with the NO_SQUISH scheme of Miller et al.,
//! J. Chem. Phys. 116, 8649 (2002) (as in LAMMPS `fix rigid/nve`).
//!
//! A body keeps its centre of mass (unwrapped), velocity, orientation quaternion q and the
//! conjugate quaternion momentum p = 2 S(q) L_body. The beads' positions and velocities are
//! always set from the body (`r = R + Q(q) d`, `v = V + ω × Q(q) d`), so the DPD thermostat
//! acts on them; their forces are summed into the body's force and torque.

use crate::body_core::Core;
use crate::error::EngineError;
use crate::particles::Particles;
use crate::pbc::PeriodicBox;
use crate::tensor::Sym3;

type Quat = [f64; 4];
type Vec3 = [f64; 3];
type Mat3 = [[f64; 3]; 3];

/// The cross product a × b.
pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn matvec(m: &Mat3, v: Vec3) -> Vec3 {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn matvec_t(m: &Mat3, v: Vec3) -> Vec3 {
    std::array::from_fn(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}

/// Rotation matrix (body → space) of a unit quaternion (w, x, y, z).
pub fn rotation_matrix(q: Quat) -> Mat3 {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Unit quaternion of a proper rotation matrix (Shepperd's method).
fn quat_from_matrix(m: &Mat3) -> Quat {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = 2.0 * (1.0 + tr).sqrt();
        [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = 2.0 * (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt();
        [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    } else if m[1][1] > m[2][2] {
        let s = 2.0 * (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt();
        [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    } else {
        let s = 2.0 * (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt();
        [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    };
    normalized(q)
}

fn normalized(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    q.map(|x| x / n)
}

/// q ⊗ (0, v): the map S(q) v of the NO_SQUISH scheme.
fn quat_vec(q: Quat, v: Vec3) -> Quat {
    [
        -q[1] * v[0] - q[2] * v[1] - q[3] * v[2],
        q[0] * v[0] + q[2] * v[2] - q[3] * v[1],
        q[0] * v[1] + q[3] * v[0] - q[1] * v[2],
        q[0] * v[2] + q[1] * v[1] - q[2] * v[0],
    ]
}

/// The vector part of S(q)ᵀ p.
fn inv_quat_vec(q: Quat, p: Quat) -> Vec3 {
    [
        -q[1] * p[0] + q[0] * p[1] + q[3] * p[2] - q[2] * p[3],
        -q[2] * p[0] - q[3] * p[1] + q[0] * p[2] + q[1] * p[3],
        -q[3] * p[0] + q[2] * p[1] - q[1] * p[2] + q[0] * p[3],
    ]
}

/// The permutation P_k of the NO_SQUISH free-rotation steps.
fn permute(k: usize, q: Quat) -> Quat {
    match k {
        1 => [-q[1], q[0], q[3], -q[2]],
        2 => [-q[2], -q[3], q[0], q[1]],
        _ => [-q[3], q[2], -q[1], q[0]],
    }
}

/// Eigen-decomposition of a symmetric 3×3 matrix by Jacobi rotations: (eigenvalues, matrix
/// whose columns are the eigenvectors).
fn symmetric_eigen(mut a: Mat3) -> (Vec3, Mat3) {
    let mut v: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        let scale = a[0][0].powi(2) + a[1][1].powi(2) + a[2][2].powi(2);
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut g: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            g[p][p] = c;
            g[q][q] = c;
            g[p][q] = s;
            g[q][p] = -s;
            // a ← gᵀ a g, v ← v g
            let mut ag = [[0.0; 3]; 3];
            for r in 0..3 {
                for col in 0..3 {
                    ag[r][col] = (0..3).map(|k| a[r][k] * g[k][col]).sum();
                }
            }
            for r in 0..3 {
                for col in 0..3 {
                    a[r][col] = (0..3).map(|k| g[k][r] * ag[k][col]).sum();
                }
            }
            let mut vg = [[0.0; 3]; 3];
            for r in 0..3 {
                for col in 0..3 {
                    vg[r][col] = (0..3).map(|k| v[r][k] * g[k][col]).sum();
                }
            }
            v = vg;
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// One rigid body.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigidBody {
    /// Tags of the beads.
    pub members: Vec<u32>,
    /// Bead positions relative to the centre of mass, in the body (principal-axis) frame.
    offsets: Vec<Vec3>,
    /// Total mass.
    pub mass: f64,
    /// Principal moments of inertia.
    pub inertia: Vec3,
    /// Centre of mass, unwrapped.
    pub com: Vec3,
    /// Centre-of-mass velocity.
    pub vel: Vec3,
    /// Orientation (body → space), unit quaternion (w, x, y, z).
    pub quat: Quat,
    /// Conjugate quaternion momentum p = 2 S(q) L_body.
    conjqm: Quat,
    /// Total force on the body from the last force evaluation.
    pub force: Vec3,
    /// Total torque about the centre of mass (space frame).
    pub torque: Vec3,
    /// The excluded-volume core that keeps other particles out of the body, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub core: Option<Core>,
}

impl RigidBody {
    /// A body at rest from bead tags, their unwrapped positions and their masses.
    pub fn new(members: Vec<u32>, positions: &[Vec3], masses: &[f64]) -> Result<Self, EngineError> {
        if members.len() < 2 || positions.len() != members.len() || masses.len() != members.len() {
            return Err(EngineError::invalid(
                "body.members",
                members.len(),
                "at least two beads, each with a position and a mass",
            ));
        }
        let mass: f64 = masses.iter().sum();
        let mut com = [0.0; 3];
        for (r, &m) in positions.iter().zip(masses) {
            for k in 0..3 {
                com[k] += m * r[k] / mass;
            }
        }
        let mut tensor = [[0.0; 3]; 3];
        for (r, &m) in positions.iter().zip(masses) {
            let d = [r[0] - com[0], r[1] - com[1], r[2] - com[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            for a in 0..3 {
                for b in 0..3 {
                    tensor[a][b] += m * ((if a == b { d2 } else { 0.0 }) - d[a] * d[b]);
                }
            }
        }
        let (inertia, mut axes) = symmetric_eigen(tensor);
        // Make the principal frame right-handed.
        let c = cross([axes[0][0], axes[1][0], axes[2][0]], [axes[0][1], axes[1][1], axes[2][1]]);
        if c[0] * axes[0][2] + c[1] * axes[1][2] + c[2] * axes[2][2] < 0.0 {
            for row in axes.iter_mut() {
                row[2] = -row[2];
            }
        }
        let quat = quat_from_matrix(&axes);
        let rot = rotation_matrix(quat);
        let offsets = positions.iter().map(|r| matvec_t(&rot, [r[0] - com[0], r[1] - com[1], r[2] - com[2]])).collect();
        Ok(Self {
            members,
            offsets,
            mass,
            inertia,
            com,
            vel: [0.0; 3],
            quat,
            conjqm: [0.0; 4],
            force: [0.0; 3],
            torque: [0.0; 3],
            core: None,
        })
    }

    /// The body-frame offset from the centre of mass of the point `r` (space frame,
    /// unwrapped): where a feature placed at `r` now sits in the body, such as a [`Core`]'s ends.
    pub fn offset_in_body(&self, r: Vec3) -> Vec3 {
        matvec_t(&rotation_matrix(self.quat), [r[0] - self.com[0], r[1] - self.com[1], r[2] - self.com[2]])
    }

    /// The body-frame offset `d` turned into the space frame at the current orientation.
    pub fn offset_in_space(&self, d: Vec3) -> Vec3 {
        matvec(&rotation_matrix(self.quat), d)
    }

    /// Checks a body read back from plain data (`field` names it in errors): one body-frame
    /// offset per member, at least two members, a positive finite mass, finite non-negative
    /// moments of inertia, a unit quaternion and finite dynamic state.
    pub(crate) fn check(&self, field: &str) -> Result<(), EngineError> {
        if self.members.len() < 2 || self.offsets.len() != self.members.len() {
            return Err(EngineError::invalid(
                format!("{field}.offsets"),
                format!("{} offsets for {} members", self.offsets.len(), self.members.len()),
                "at least two members and one offset per member",
            ));
        }
        if !(self.mass > 0.0 && self.mass.is_finite()) {
            return Err(EngineError::invalid(format!("{field}.mass"), self.mass, "a positive finite mass"));
        }
        if !self.inertia.iter().all(|&i| i >= 0.0 && i.is_finite()) {
            return Err(EngineError::invalid(
                format!("{field}.inertia"),
                format!("{:?}", self.inertia),
                "finite non-negative principal moments",
            ));
        }
        let norm2: f64 = self.quat.iter().map(|q| q * q).sum();
        if (norm2 - 1.0).abs() >= 1e-9 || norm2.is_nan() {
            return Err(EngineError::invalid(format!("{field}.quat"), format!("{:?}", self.quat), "a unit quaternion"));
        }
        let vectors = [("com", &self.com), ("vel", &self.vel), ("force", &self.force), ("torque", &self.torque)];
        for (name, v) in vectors {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(EngineError::invalid(format!("{field}.{name}"), format!("{v:?}"), "finite components"));
            }
        }
        if !self.conjqm.iter().all(|x| x.is_finite()) {
            return Err(EngineError::invalid(
                format!("{field}.conjqm"),
                format!("{:?}", self.conjqm),
                "finite components",
            ));
        }
        if let Some(d) = self.offsets.iter().find(|d| !d.iter().all(|x| x.is_finite())) {
            return Err(EngineError::invalid(format!("{field}.offsets"), format!("{d:?}"), "finite components"));
        }
        if let Some(core) = &self.core {
            core.check(&format!("{field}.core"))?;
        }
        Ok(())
    }

    /// Angular momentum in the body frame.
    pub fn angular_momentum_body(&self) -> Vec3 {
        inv_quat_vec(self.quat, self.conjqm).map(|x| 0.5 * x)
    }

    /// Angular momentum about the centre of mass, space frame.
    pub fn angular_momentum(&self) -> Vec3 {
        matvec(&rotation_matrix(self.quat), self.angular_momentum_body())
    }

    /// Angular velocity, space frame.
    pub fn omega(&self) -> Vec3 {
        let lb = self.angular_momentum_body();
        let wb: Vec3 = std::array::from_fn(|k| if self.inertia[k] > 0.0 { lb[k] / self.inertia[k] } else { 0.0 });
        matvec(&rotation_matrix(self.quat), wb)
    }

    /// Sets the angular velocity (space frame).
    pub fn set_omega(&mut self, omega: Vec3) {
        let wb = matvec_t(&rotation_matrix(self.quat), omega);
        let lb: Vec3 = std::array::from_fn(|k| self.inertia[k] * wb[k]);
        self.conjqm = quat_vec(self.quat, lb).map(|x| 2.0 * x);
    }

    /// Rotational kinetic energy ½ Σ L_k² / I_k.
    pub fn rotational_energy(&self) -> f64 {
        let lb = self.angular_momentum_body();
        (0..3).map(|k| if self.inertia[k] > 0.0 { 0.5 * lb[k] * lb[k] / self.inertia[k] } else { 0.0 }).sum()
    }

    /// Translational kinetic energy ½ M V².
    pub fn translational_energy(&self) -> f64 {
        0.5 * self.mass * (self.vel[0] * self.vel[0] + self.vel[1] * self.vel[1] + self.vel[2] * self.vel[2])
    }

    /// Half kick of length `h`: V += h F / M and p += 2h S(q) τ_body.
    pub fn kick(&mut self, h: f64) {
        self.kick_with(h, self.force, self.torque);
    }

    /// [`Self::kick`] by a given force and torque (a part of the body's, such as its bonds').
    pub fn kick_with(&mut self, h: f64, force: Vec3, torque: Vec3) {
        for k in 0..3 {
            self.vel[k] += h * force[k] / self.mass;
        }
        let tb = matvec_t(&rotation_matrix(self.quat), torque);
        let dp = quat_vec(self.quat, tb);
        for k in 0..4 {
            self.conjqm[k] += 2.0 * h * dp[k];
        }
    }

    /// Free flight for `dt`: R += dt V and the NO_SQUISH sequence of free rotations.
    pub fn drift(&mut self, dt: f64) {
        for k in 0..3 {
            self.com[k] += dt * self.vel[k];
        }
        for (axis, step) in [(3, 0.5 * dt), (2, 0.5 * dt), (1, dt), (2, 0.5 * dt), (3, 0.5 * dt)] {
            self.free_rotate(axis, step);
        }
        self.quat = normalized(self.quat);
    }

    fn free_rotate(&mut self, k: usize, dt: f64) {
        let inertia = self.inertia[k - 1];
        if inertia <= 0.0 {
            return;
        }
        let kq = permute(k, self.quat);
        let kp = permute(k, self.conjqm);
        let phi = (0..4).map(|c| self.conjqm[c] * kq[c]).sum::<f64>() / (4.0 * inertia);
        let (s, c) = (phi * dt).sin_cos();
        for n in 0..4 {
            self.quat[n] = c * self.quat[n] + s * kq[n];
            self.conjqm[n] = c * self.conjqm[n] + s * kp[n];
        }
    }

    /// Sets the beads' positions (keeping their image counts) and velocities from the body.
    pub fn place_members(&self, bx: &PeriodicBox, p: &mut Particles) {
        let motion = self.motion_of_members();
        for (k, &tag) in self.members.iter().enumerate() {
            let i = p.index_of(tag);
            self.place_member(bx, p, i, motion(k));
        }
    }

    /// [`Self::place_members`] for some members only, given as (member index, storage index):
    /// the members with bonds, which are all that bond substeps read between full placements.
    pub fn place_some_members(&self, bx: &PeriodicBox, p: &mut Particles, which: &[(usize, usize)]) {
        let motion = self.motion_of_members();
        for &(k, i) in which {
            self.place_member(bx, p, i, motion(k));
        }
    }

    /// Puts the member at storage index `i` where the body's motion `(s, v)` says.
    fn place_member(&self, bx: &PeriodicBox, p: &mut Particles, i: usize, motion: (Vec3, Vec3)) {
        (p.pos[i], p.vel[i]) = self.member_state(bx, p.image[i], motion);
    }

    /// The position and velocity of a member in image `img` from the body's motion `(s, v)`.
    #[inline]
    fn member_state(&self, bx: &PeriodicBox, img: [i32; 3], (s, v): (Vec3, Vec3)) -> (Vec3, Vec3) {
        let shift = bx.image_displacement(img);
        let r = std::array::from_fn(|k| self.com[k] + s[k] - shift[k]);
        // Under Lees–Edwards shear the bead's image moves relative to the box.
        (r, [v[0] - bx.image_velocity(img), v[1], v[2]])
    }

    /// Each member's position relative to the centre of mass and its velocity V + ω × s
    /// (space frame), in member order: what [`Self::place_members`] sets, for storage that
    /// holds some of the members only (a domain's).
    pub fn member_motion(&self) -> Vec<(Vec3, Vec3)> {
        let motion = self.motion_of_members();
        (0..self.offsets.len()).map(motion).collect()
    }

    /// [`Self::member_motion`] one member at a time (the orientation's rotation taken once):
    /// for storage that holds a few of the members.
    pub fn motion_of_members(&self) -> impl Fn(usize) -> (Vec3, Vec3) + '_ {
        let rot = rotation_matrix(self.quat);
        let omega = self.omega();
        move |k| {
            let s = matvec(&rot, self.offsets[k]);
            let w = cross(omega, s);
            (s, std::array::from_fn(|c| self.vel[c] + w[c]))
        }
    }

    /// The force, torque and virial correction (as [`Self::sum_forces`]) of forces on some of
    /// the members, given as (member index, force): a domain's share of the body's.
    pub fn sum_member_forces(&self, forces: impl Iterator<Item = (usize, Vec3)>) -> (Vec3, Vec3, Sym3) {
        let rot = rotation_matrix(self.quat);
        let (mut f, mut t) = ([0.0; 3], [0.0; 3]);
        let mut virial = Sym3::default();
        for (k, fi) in forces {
            let s = matvec(&rot, self.offsets[k]);
            let tau = cross(s, fi);
            for c in 0..3 {
                f[c] += fi[c];
                t[c] += tau[c];
            }
            virial.add_sym_outer(s.map(|x| -x), fi);
        }
        (f, t, virial)
    }

    /// Sums the beads' forces into the body's force and torque and returns the rigid-body
    /// virial correction −Σ s ⊗ f (s = bead position relative to the centre of mass), which
    /// turns the bead virial into the molecular one.
    pub fn gather_forces(&mut self, p: &Particles) -> Sym3 {
        let (f, t, virial) = self.sum_forces(p, &p.force);
        self.force = f;
        self.torque = t;
        virial
    }

    /// The force, torque and virial correction (as [`Self::gather_forces`]) of the bead forces
    /// `force` (by storage index), without storing them: for a part of the forces, such as the
    /// bonds' in a multiple-time-step substep.
    pub fn sum_forces(&self, p: &Particles, force: &[[f64; 3]]) -> (Vec3, Vec3, Sym3) {
        self.sum_member_forces(self.members.iter().enumerate().map(|(k, &tag)| (k, force[p.index_of(tag)])))
    }
}

/// Positions and velocities written by tasks that each own a disjoint set of particles.
struct SharedMotion {
    pos: *mut Vec3,
    vel: *mut Vec3,
}
// SAFETY: the tasks sharing it write disjoint elements (see `update_and_place`).
unsafe impl Sync for SharedMotion {}
unsafe impl Send for SharedMotion {}

/// Applies `update` to every body and then places its members (as
/// [`RigidBody::place_members`]), the bodies in parallel: the task of body k writes only the
/// particles whose `body` is k, so no two tasks touch one particle. The results are those of
/// the bodies one after another, bit for bit.
///
/// # Panics
/// If a member of body k is not marked as belonging to body k (a system not built by
/// [`crate::System::add_body`]).
pub fn update_and_place(
    bodies: &mut [RigidBody],
    bx: &PeriodicBox,
    p: &mut Particles,
    update: impl Fn(&mut RigidBody) + Sync,
) {
    use rayon::prelude::*;
    let out = SharedMotion { pos: p.pos.as_mut_ptr(), vel: p.vel.as_mut_ptr() };
    let n = p.pos.len();
    let p = &*p;
    let (image, owner) = (&p.image, &p.body);
    bodies.par_iter_mut().enumerate().for_each(|(k, b)| {
        update(b);
        let motion = b.motion_of_members();
        for (m, &tag) in b.members.iter().enumerate() {
            let i = p.index_of(tag);
            assert!(i < n && owner[i] == k as u32, "member {tag} of body {k} is marked as of body {}", owner[i]);
            let (r, v) = b.member_state(bx, image[i], motion(m));
            let out = &out;
            // SAFETY: i < n, and only the task of body owner[i] = k writes element i.
            unsafe {
                *out.pos.add(i) = r;
                *out.vel.add(i) = v;
            }
        }
    });
}

/// [`RigidBody::gather_forces`] of every body, the bodies in parallel; returns the sum of
/// their virial corrections, added in body order (so the same for any thread count).
pub fn gather_all_forces(bodies: &mut [RigidBody], p: &Particles) -> Sym3 {
    use rayon::prelude::*;
    let each: Vec<Sym3> = bodies.par_iter_mut().map(|b| b.gather_forces(p)).collect();
    each.into_iter().fold(Sym3::default(), |mut a, v| {
        a += v;
        a
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trip() {
        let q = normalized([0.3, -0.5, 0.7, 0.2]);
        let back = quat_from_matrix(&rotation_matrix(q));
        let sign = if back[0] * q[0] < 0.0 { -1.0 } else { 1.0 };
        for k in 0..4 {
            assert!((back[k] * sign - q[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn omega_round_trip() {
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.0, 1.5, 0.3], [0.4, 0.1, 2.0]];
        let mut b = RigidBody::new(vec![0, 1, 2, 3], &pos, &[1.0; 4]).unwrap();
        b.set_omega([0.3, -0.2, 0.7]);
        let w = b.omega();
        for (a, e) in w.iter().zip([0.3, -0.2, 0.7]) {
            assert!((a - e).abs() < 1e-12, "{w:?}");
        }
        // L = Σ m s × (ω × s) equals I ω.
        let l = b.angular_momentum();
        let mut direct = [0.0; 3];
        for r in &pos {
            let s = [r[0] - b.com[0], r[1] - b.com[1], r[2] - b.com[2]];
            let v = cross([0.3, -0.2, 0.7], s);
            let c = cross(s, v);
            for k in 0..3 {
                direct[k] += c[k];
            }
        }
        for k in 0..3 {
            assert!((l[k] - direct[k]).abs() < 1e-12, "{l:?} vs {direct:?}");
        }
    }
}
