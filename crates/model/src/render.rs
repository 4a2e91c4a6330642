//! Frames of a run's `trajectory.gsd` as [`Scene`]s for [`biofilm_analysis::render`]: what
//! `biofilm render` draws.
//!
//! A frame holds every bead's wrapped position, image counts, type and rigid body, and the
//! bonds with their types (see [`biofilm_engine::gsd`]). The solvent is dropped first. Each
//! bacterium (the beads of one body) and each chain (the beads joined by backbone bonds) is
//! drawn whole: its beads unwrapped with their image counts, then moved by one box vector so
//! that its centre lies in the box. A bond whose ends then lie in different images (a
//! crosslink between two objects on opposite sides of the boundary) is drawn from each end
//! towards the other's nearest image, never across the picture. The time is the frame's step
//! times the time step of the run's `config.toml`, where there is one beside the file.

use crate::builder::bond_types as bond_kind;
use crate::config::Config;
use crate::files::trajectory::{Particles, particles};
use anyhow::{Context, Result, bail};
use biofilm_analysis::render::{Bead, BeadKind, Bond, BondKind, Scene};
use biofilm_engine::PeriodicBox;
use biofilm_engine::gsd::GsdReader;
use std::path::{Path, PathBuf};

/// A trajectory opened for drawing: the GSD file and, if known, the run's time step.
pub struct Trajectory {
    gsd: GsdReader,
    path: PathBuf,
    dt: Option<f64>,
}

impl Trajectory {
    /// Opens a run directory (its `trajectory.gsd`) or a GSD file; the time step comes from the
    /// `config.toml` in the same directory, if there is one (else the frames are labelled by step).
    pub fn open(input: &Path) -> Result<Self> {
        let path = if input.is_dir() { input.join("trajectory.gsd") } else { input.to_path_buf() };
        if !path.exists() {
            if input.is_dir() {
                bail!("{} is not a run directory with a trajectory: it has no trajectory.gsd", input.display());
            }
            bail!("{}: no such file or directory (give a run directory or a GSD file)", input.display());
        }
        let gsd = GsdReader::open(&path).with_context(|| format!("opening {}", path.display()))?;
        let config = path.parent().unwrap_or(Path::new(".")).join("config.toml");
        let dt = if config.is_file() {
            let text = std::fs::read_to_string(&config).with_context(|| format!("reading {}", config.display()))?;
            Some(Config::from_stored_toml(&text).with_context(|| format!("in {}", config.display()))?.run.dt)
        } else {
            None
        };
        Ok(Self { gsd, path, dt })
    }

    /// The GSD file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of frames.
    pub fn frames(&self) -> u64 {
        self.gsd.frames()
    }

    /// The index of frame `frame`: from the start if it is 0 or more, from the end if negative
    /// (−1 the last); an error naming the frame count if there is no such frame.
    pub fn frame_index(&self, frame: i64) -> Result<u64> {
        let n = self.frames();
        if n == 0 {
            bail!("{} holds no frame", self.path.display());
        }
        let index = if frame < 0 { n as i128 + frame as i128 } else { frame as i128 };
        if !(0..n as i128).contains(&index) {
            bail!(
                "frame {frame} is beyond {}, which has {n} frame(s): give 0 to {}, or -{n} to -1 counting from the end",
                self.path.display(),
                n - 1
            );
        }
        Ok(index as u64)
    }

    /// `count` frames evenly spaced from the first to the last (the last alone for one).
    pub fn evenly_spaced(&self, count: usize) -> Result<Vec<u64>> {
        let n = self.frames();
        if count == 0 || count as u64 > n {
            bail!(
                "a strip of {count} frame(s) from {}, which has {n} frame(s): the strip takes 1 to {n} frames",
                self.path.display()
            );
        }
        if count == 1 {
            return Ok(vec![n - 1]);
        }
        Ok((0..count as u64).map(|k| ((k * (n - 1)) as f64 / (count - 1) as f64).round() as u64).collect())
    }

    /// Frame `f` as a [`Scene`]: bacteria and chains whole, the solvent left out, the caption
    /// the time (or the step) and the crosslink counts.
    pub fn scene(&self, f: u64) -> Result<Scene> {
        let (gsd, path) = (&self.gsd, self.path.as_path());
        let at = || format!("{}: frame {f}", path.display());
        if f >= gsd.frames() {
            bail!("frame {f} is beyond {}, which has {} frame(s)", path.display(), gsd.frames());
        }
        let Particles { step, l, tilt_xz, typeid, body, pos, image } = particles(gsd, path, f)?;
        let need = |what: &str| format!("{}: frame {f} has no {what}", path.display());
        let type_names = gsd.read_strings(f, "particles/types")?.with_context(|| need("particles/types"))?;
        let bond_names = gsd.read_strings(f, "bonds/types")?.with_context(|| need("bonds/types"))?;
        let bond_typeid = gsd.read_u32(f, "bonds/typeid")?.with_context(|| need("bonds/typeid"))?;
        let group = gsd.read_u32(f, "bonds/group")?.with_context(|| need("bonds/group"))?;
        if group.len() != 2 * bond_typeid.len() {
            bail!("{}: bonds/group holds {} ends for {} bonds", at(), group.len(), bond_typeid.len());
        }
        let n = typeid.len();
        // What each particle type is drawn as (None: the solvent, not drawn).
        let kinds = type_names
            .iter()
            .map(|t| match t.as_str() {
                "S" => Ok(None),
                "P" => Ok(Some(BeadKind::Polymer)),
                "B" => Ok(Some(BeadKind::Shell)),
                "BS" => Ok(Some(BeadKind::Sticky)),
                other => bail!("{}: particle type {other:?} is none of the model's S, P, B and BS", at()),
            })
            .collect::<Result<Vec<_>>>()?;
        let kind_of = |i: usize| -> Result<Option<BeadKind>> {
            match kinds.get(typeid[i] as usize) {
                Some(k) => Ok(*k),
                None => bail!("{}: particle {i} has type id {} of {} types", at(), typeid[i], kinds.len()),
            }
        };
        let bond_kinds = bond_names
            .iter()
            .map(|t| match bond_kind::NAMES.iter().position(|m| m == t).map(|k| k as u16) {
                Some(bond_kind::BACKBONE) => Ok(BondKind::Backbone),
                Some(bond_kind::CROSSLINK_PP) => Ok(BondKind::CrosslinkPp),
                Some(bond_kind::CROSSLINK_PB) => Ok(BondKind::CrosslinkPb),
                _ => bail!("{}: bond type {t:?} is none of the model's {:?}", at(), bond_kind::NAMES),
            })
            .collect::<Result<Vec<_>>>()?;
        let bonds = (0..bond_typeid.len())
            .map(|k| {
                let (a, b) = (group[2 * k] as usize, group[2 * k + 1] as usize);
                let Some(&kind) = bond_kinds.get(bond_typeid[k] as usize) else {
                    bail!("{}: bond {k} has type id {} of {} bond types", at(), bond_typeid[k], bond_kinds.len());
                };
                if a >= n || b >= n {
                    bail!("{}: bond {k} joins particles {a} and {b}, but there are {n}", at());
                }
                Ok((kind, a, b))
            })
            .collect::<Result<Vec<_>>>()?;

        let mut pbox = PeriodicBox::new(l, 0.0).with_context(at)?;
        // GSD's xz tilt is the Lees–Edwards offset over Lz: the strain.
        pbox.set_shear(tilt_xz, 0.0);
        // Drawn beads and their unwrapped positions in the engine's box [0, L) (the file's
        // positions are shifted by −L/2).
        let mut drawn: Vec<usize> = Vec::new();
        let mut slot = vec![usize::MAX; n];
        let mut beads = Vec::new();
        for i in 0..n {
            if let Some(kind) = kind_of(i)? {
                let r = std::array::from_fn(|k| pos[3 * i + k] as f64 + 0.5 * l[k]);
                let position = pbox.unwrap(r, std::array::from_fn(|k| image[3 * i + k]));
                slot[i] = drawn.len();
                drawn.push(i);
                beads.push(Bead { position, kind });
            }
        }
        // Objects: bodies, and chains as the connected components of the backbone bonds.
        let mut parent: Vec<usize> = (0..drawn.len()).collect();
        fn root(parent: &mut [usize], mut x: usize) -> usize {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        }
        let mut body_root: std::collections::HashMap<i32, usize> = std::collections::HashMap::new();
        for (s, &i) in drawn.iter().enumerate() {
            if body[i] >= 0 {
                let r = *body_root.entry(body[i]).or_insert(s);
                parent[s] = r;
            }
        }
        for &(kind, a, b) in &bonds {
            if kind == BondKind::Backbone && slot[a] != usize::MAX && slot[b] != usize::MAX {
                let (ra, rb) = (root(&mut parent, slot[a]), root(&mut parent, slot[b]));
                parent[ra] = rb;
            }
        }
        // Each object moved whole so that its centre lies in the box.
        let mut sum = vec![([0.0; 3], 0usize); drawn.len()];
        for s in 0..drawn.len() {
            let r = root(&mut parent, s);
            for k in 0..3 {
                sum[r].0[k] += beads[s].position[k];
            }
            sum[r].1 += 1;
        }
        let shift: Vec<[f64; 3]> = sum
            .iter()
            .map(|&(c, m)| {
                if m == 0 {
                    return [0.0; 3];
                }
                let centre = c.map(|x| x / m as f64);
                let inside = pbox.wrapped(centre);
                std::array::from_fn(|k| inside[k] - centre[k])
            })
            .collect();
        for s in 0..drawn.len() {
            let d = shift[root(&mut parent, s)];
            for k in 0..3 {
                beads[s].position[k] += d[k];
            }
        }

        let (mut n_pp, mut n_pb) = (0, 0);
        let mut segments = Vec::with_capacity(bonds.len());
        for &(kind, a, b) in &bonds {
            let (sa, sb) = (slot[a], slot[b]);
            if sa == usize::MAX || sb == usize::MAX {
                bail!("{}: a {kind:?} bond joins particles {a} and {b}, one of them a solvent bead", at());
            }
            n_pp += usize::from(kind == BondKind::CrosslinkPp);
            n_pb += usize::from(kind == BondKind::CrosslinkPb);
            let (ra, rb) = (beads[sa].position, beads[sb].position);
            let mi = pbox.minimum_image(std::array::from_fn(|k| rb[k] - ra[k]));
            let towards_b: [f64; 3] = std::array::from_fn(|k| ra[k] + mi[k]);
            if (0..3).map(|k| (towards_b[k] - rb[k]).powi(2)).sum::<f64>() < 1e-6 {
                segments.push(Bond { ends: [ra, rb], kind });
            } else {
                segments.push(Bond { ends: [ra, towards_b], kind });
                segments.push(Bond { ends: [rb, std::array::from_fn(|k| rb[k] - mi[k])], kind });
            }
        }
        let when = match self.dt {
            Some(dt) => format!("t = {:.1} τ0", step as f64 * dt),
            None => format!("step {step}"),
        };
        let caption = format!("{when} · {n_pp} p–p, {n_pb} p–b crosslinks");
        Ok(Scene { box_lengths: l, beads, bonds: segments, caption })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builder::types;
    use biofilm_engine::gsd::GsdWriter;
    use biofilm_engine::{BondType, ParticleType, System};

    const L: f64 = 8.0;

    /// A fresh empty directory under the system temporary directory.
    fn temp_dir(name: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let dir = std::env::temp_dir().join(format!("biofilm-render-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Writes `frames` frames of a tiny system into `dir/trajectory.gsd` (frame k at step
    /// 10 k): a chain of 4 beads through the boundary at x = L (tags 0–3, its centre at
    /// x = L + 0.1), a body through it too (tags 4–6: sticky, plain, sticky; its centre at
    /// x = 7.7), two solvent beads, a lone polymer bead (tag 9), a p–p crosslink 1–9 inside the
    /// box and a p–b crosslink 0–4 through the boundary at y = L.
    fn tiny(dir: &Path, frames: u64) {
        let types = ["S", "P", "B", "BS"].iter().map(|n| ParticleType { name: (*n).into(), mass: 1.0 }).collect();
        let mut sys = System::new(PeriodicBox::cubic(L, 2.0).unwrap(), types).unwrap();
        for name in bond_kind::NAMES {
            sys.bonds.add_type(name, BondType::harmonic(30.0, 0.5)).unwrap();
        }
        let mut prev = None;
        for k in 0..4 {
            let t = sys.add_particle([7.2 + 0.6 * k as f64, 0.3, 4.0], types::POLYMER).unwrap();
            if let Some(p) = prev {
                sys.bonds.add(p, t, bond_kind::BACKBONE).unwrap();
            }
            prev = Some(t);
        }
        for (r, kind) in
            [([7.2, 7.6, 4.0], types::STICKY), ([7.7, 7.6, 4.0], types::BACTERIUM), ([8.2, 7.6, 4.0], types::STICKY)]
        {
            let t = sys.add_particle(r, kind).unwrap();
            let i = sys.particles.index_of(t);
            sys.particles.body[i] = 0;
        }
        sys.add_particle([1.0, 1.0, 1.0], types::SOLVENT).unwrap();
        sys.add_particle([2.0, 5.0, 3.0], types::SOLVENT).unwrap();
        sys.add_particle([0.0, 0.9, 4.0], types::POLYMER).unwrap();
        sys.bonds.add(1, 9, bond_kind::CROSSLINK_PP).unwrap();
        sys.bonds.add(0, 4, bond_kind::CROSSLINK_PB).unwrap();
        let mut gsd = GsdWriter::create(dir.join("trajectory.gsd"), "test").unwrap();
        for k in 0..frames {
            gsd.write_frame(10 * k, &sys, &bond_kind::NAMES).unwrap();
        }
    }

    #[test]
    fn a_frame_is_drawn_without_solvent_with_its_objects_whole() {
        let dir = temp_dir("scene");
        tiny(&dir, 2);
        std::fs::write(dir.join("config.toml"), "[run]\ndt = 0.05\n").unwrap();
        let t = Trajectory::open(&dir).unwrap();
        let s = t.scene(1).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(s.box_lengths, [L; 3]);
        assert_eq!(s.caption, "t = 0.5 τ0 · 1 p–p, 1 p–b crosslinks");
        let count = |k: BeadKind| s.beads.iter().filter(|b| b.kind == k).count();
        assert_eq!(
            (s.beads.len(), count(BeadKind::Polymer), count(BeadKind::Sticky), count(BeadKind::Shell)),
            (8, 5, 2, 1)
        );
        // The chain is whole, its beads 0.6 apart along x, moved one box length back so that its
        // centre is in the box; the body is whole where it is, its last bead beyond x = L.
        let xs: Vec<f64> = s.beads.iter().map(|b| b.position[0]).collect();
        for (x, want) in xs.iter().zip([-0.8, -0.2, 0.4, 1.0, 7.2, 7.7, 8.2, 0.0]) {
            assert!((x - want).abs() < 1e-5, "{xs:?}");
        }
        // Backbone bonds join neighbours directly; the p–b crosslink from bead 0 (y = 0.3) to the
        // sticky bead 4 at y = 7.6 goes through the boundary: two segments, each 0.7 long in y.
        let of = |k: BondKind| s.bonds.iter().filter(|b| b.kind == k).collect::<Vec<_>>();
        assert_eq!((of(BondKind::Backbone).len(), of(BondKind::CrosslinkPp).len()), (3, 1));
        let pb = of(BondKind::CrosslinkPb);
        assert_eq!(pb.len(), 2);
        for b in pb {
            let d: [f64; 3] = std::array::from_fn(|k| b.ends[1][k] - b.ends[0][k]);
            assert!((d[1].abs() - 0.7).abs() < 1e-5 && d[2].abs() < 1e-5, "{b:?}");
        }
    }

    #[test]
    fn frames_count_from_either_end_and_a_frame_beyond_is_an_error_naming_the_count() {
        let dir = temp_dir("frames");
        tiny(&dir, 5);
        let t = Trajectory::open(&dir.join("trajectory.gsd")).unwrap();
        assert_eq!([0, 4, -1, -5].map(|f| t.frame_index(f).unwrap()), [0, 4, 4, 0]);
        for f in [5, -6, i64::MIN, i64::MAX] {
            let e = format!("{:#}", t.frame_index(f).unwrap_err());
            assert!(e.contains(&format!("frame {f} is beyond")) && e.contains("has 5 frame(s)"), "{e}");
            assert!(e.contains("give 0 to 4, or -5 to -1"), "{e}");
        }
        assert!(t.scene(5).is_err());
        assert_eq!(t.evenly_spaced(3).unwrap(), [0, 2, 4]);
        assert_eq!(t.evenly_spaced(1).unwrap(), [4]);
        assert_eq!(t.evenly_spaced(5).unwrap(), [0, 1, 2, 3, 4]);
        for k in [0, 6] {
            let e = format!("{:#}", t.evenly_spaced(k).unwrap_err());
            assert!(e.contains("the strip takes 1 to 5 frames"), "{e}");
        }
        // No config.toml beside the file: the caption gives the step.
        assert!(t.scene(2).unwrap().caption.starts_with("step 20 · "));
        let e = format!("{:#}", Trajectory::open(&dir.join("missing.gsd")).err().unwrap());
        assert!(e.contains("missing.gsd: no such file"), "{e}");
        std::fs::remove_file(dir.join("trajectory.gsd")).unwrap();
        let e = format!("{:#}", Trajectory::open(&dir).err().unwrap());
        assert!(e.contains("it has no trajectory.gsd"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
