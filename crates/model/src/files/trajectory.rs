//! `trajectory.gsd` read back as the crosslink network of a frame: chains (connected by backbone
//! bonds) and bacteria (rigid bodies) as nodes, crosslinks as edges with their displacement
//! vectors, for [`biofilm_analysis::network`]. Particle and bond types are those of
//! [`crate::builder`].

use crate::builder::bond_types as bond_kind;
use crate::builder::{point_segment, types};
use anyhow::{Context, Result, bail};
use biofilm_analysis::network::{Edge, Network, NodeKind};
use biofilm_engine::gsd::GsdReader;
use std::collections::HashMap;
use std::path::Path;

/// The network of the last frame of a trajectory, with that frame's step.
///
/// Nodes: the chains (connected components of the backbone bonds) and the bacteria (rigid-body
/// indices). A node's internal geometry comes from unwrapped positions (wrapped position + image
/// · L): the engine moves a chain's beads and a rigid body's beads continuously and counts their
/// images, so each node is contiguous in unwrapped space (checked here for every backbone bond).
/// A crosslink's own vector is the minimum image of its wrapped ends: crosslinks are created
/// between wrapped neighbours, so their unwrapped vector may be off by box vectors.
pub fn last_frame_network(path: &Path) -> Result<(u64, Network)> {
    let gsd = GsdReader::open(path).with_context(|| format!("opening {}", path.display()))?;
    let frames = gsd.frames();
    if frames == 0 {
        bail!("{} holds no frame", path.display());
    }
    let f = frames - 1;
    let Particles { step, l, typeid, body, pos, image, .. } = particles(&gsd, path, f)?;
    let need = |what: &str| format!("{}: frame {f} has no {what}", path.display());
    let types = gsd.read_strings(f, "particles/types")?.with_context(|| need("particles/types"))?;
    let bond_types = gsd.read_strings(f, "bonds/types")?.with_context(|| need("bonds/types"))?;
    let bond_typeid = gsd.read_u32(f, "bonds/typeid")?.with_context(|| need("bonds/typeid"))?;
    let group = gsd.read_u32(f, "bonds/group")?.with_context(|| need("bonds/group"))?;
    let n = typeid.len();
    if group.len() != 2 * bond_typeid.len() {
        bail!("{}: frame {f} has chunks of inconsistent lengths", path.display());
    }
    // The frame holds the system's types in the builder's index order.
    if types.len() <= types::POLYMER as usize {
        bail!("{}: frame {f} has {} particle types, not the model's", path.display(), types.len());
    }
    let polymer = u32::from(types::POLYMER);
    let bond_type = |t: u16| bond_types.iter().position(|n| n == bond_kind::NAMES[t as usize]).map(|k| k as u32);
    let (backbone, pp, pb) =
        (bond_type(bond_kind::BACKBONE), bond_type(bond_kind::CROSSLINK_PP), bond_type(bond_kind::CROSSLINK_PB));
    let wrapped = |i: usize| -> [f64; 3] { std::array::from_fn(|k| pos[3 * i + k] as f64) };
    let unwrapped = |i: usize| -> [f64; 3] { std::array::from_fn(|k| wrapped(i)[k] + image[3 * i + k] as f64 * l[k]) };
    let bonds = || (0..bond_typeid.len()).map(|k| (bond_typeid[k], group[2 * k] as usize, group[2 * k + 1] as usize));

    // Chains: union–find over backbone bonds between polymer beads.
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for (t, a, b) in bonds() {
        if Some(t) != backbone {
            continue;
        }
        if a >= n || b >= n || typeid[a] != polymer || typeid[b] != polymer {
            bail!("{}: backbone bond {a}–{b} does not join two polymer beads", path.display());
        }
        let (ua, ub) = (unwrapped(a), unwrapped(b));
        if (0..3).any(|k| (ub[k] - ua[k]).abs() > 0.5 * l[k]) {
            bail!("{}: backbone bond {a}–{b} spans half the box in unwrapped coordinates", path.display());
        }
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        parent[ra] = rb;
    }
    // Node of every bead (None for beads that belong to no chain or bacterium).
    let mut node_of: Vec<Option<usize>> = vec![None; n];
    let mut nodes: Vec<NodeKind> = Vec::new();
    let mut by_key: HashMap<(bool, usize), usize> = HashMap::new();
    for i in 0..n {
        let key = if typeid[i] == polymer {
            (true, root(&mut parent, i))
        } else if body[i] >= 0 {
            (false, body[i] as usize)
        } else {
            continue;
        };
        let id = *by_key.entry(key).or_insert_with(|| {
            nodes.push(if key.0 { NodeKind::Chain } else { NodeKind::Bacterium });
            nodes.len() - 1
        });
        node_of[i] = Some(id);
    }
    let mut centre = vec![[0.0; 3]; nodes.len()];
    let mut count = vec![0usize; nodes.len()];
    for i in 0..n {
        if let Some(id) = node_of[i] {
            let u = unwrapped(i);
            for k in 0..3 {
                centre[id][k] += u[k];
            }
            count[id] += 1;
        }
    }
    for (c, m) in centre.iter_mut().zip(&count) {
        *c = c.map(|x| x / *m as f64);
    }
    let mut edges = Vec::new();
    for (t, i, j) in bonds() {
        if Some(t) != pp && Some(t) != pb {
            continue;
        }
        let (Some(a), Some(b)) = (node_of.get(i).copied().flatten(), node_of.get(j).copied().flatten()) else {
            bail!("{}: crosslink {i}–{j} has an end on no chain or bacterium", path.display());
        };
        let want_pb = Some(t) == pb;
        if (nodes[a] == NodeKind::Bacterium || nodes[b] == NodeKind::Bacterium) != want_pb {
            bail!("{}: crosslink {i}–{j} of type {} joins a {:?} and a {:?}", path.display(), t, nodes[a], nodes[b]);
        }
        let (ri, rj, ui, uj) = (wrapped(i), wrapped(j), unwrapped(i), unwrapped(j));
        let displacement = std::array::from_fn(|k| {
            let d = rj[k] - ri[k];
            let mi = d - l[k] * (d / l[k]).round();
            (ui[k] - centre[a][k]) + mi + (centre[b][k] - uj[k])
        });
        edges.push(Edge { a, b, displacement });
    }
    Ok((step, Network { nodes, edges, box_lengths: l }))
}

/// What the readers of a frame (these and [`crate::render`]) take of it: its step, box (edges
/// and xz tilt) and per-particle chunks, checked to be there and of consistent lengths.
pub(crate) struct Particles {
    pub(crate) step: u64,
    pub(crate) l: [f64; 3],
    pub(crate) tilt_xz: f64,
    pub(crate) typeid: Vec<u32>,
    pub(crate) body: Vec<i32>,
    pub(crate) pos: Vec<f32>,
    pub(crate) image: Vec<i32>,
}

/// Reads frame `f` of `gsd` (the file `path`, for errors) as [`Particles`].
pub(crate) fn particles(gsd: &GsdReader, path: &Path, f: u64) -> Result<Particles> {
    let need = |what: &str| format!("{}: frame {f} has no {what}", path.display());
    let step = gsd.step(f)?.with_context(|| need("configuration/step"))?;
    let bx = gsd.read_f32(f, "configuration/box")?.with_context(|| need("configuration/box"))?;
    if bx.len() < 3 {
        bail!(
            "{}: frame {f} has a configuration/box of {} values, not Lx, Ly, Lz and the tilts",
            path.display(),
            bx.len()
        );
    }
    let typeid = gsd.read_u32(f, "particles/typeid")?.with_context(|| need("particles/typeid"))?;
    let body = gsd.read_i32(f, "particles/body")?.with_context(|| need("particles/body"))?;
    let pos = gsd.read_f32(f, "particles/position")?.with_context(|| need("particles/position"))?;
    let image = gsd.read_i32(f, "particles/image")?.with_context(|| need("particles/image"))?;
    let n = typeid.len();
    if body.len() != n || pos.len() != 3 * n || image.len() != 3 * n {
        bail!("{}: frame {f} has chunks of inconsistent lengths", path.display());
    }
    Ok(Particles {
        step,
        l: std::array::from_fn(|k| bx[k] as f64),
        tilt_xz: bx.get(4).map_or(0.0, |&t| t as f64),
        typeid,
        body,
        pos,
        image,
    })
}

/// How deep below a shell's surface a bead counts as inside the bacterium (rc): half the shell's
/// bead spacing, deeper than a bead of the fluid pressed into a gap between shell beads.
pub const INSIDE_DEPTH: f64 = 0.5;

/// Bins of [`BacteriaContents::solvent_by_distance`]: the signed distance s = d − R of a solvent
/// bead from a bacterium's surface (d its distance from the axis segment), from −R to
/// [`SURFACE_PROFILE_REACH`] in steps of this (rc).
pub const SURFACE_PROFILE_BIN: f64 = 0.05;

/// How far outside a bacterium's surface the solvent profile reaches (rc).
pub const SURFACE_PROFILE_REACH: f64 = 3.0;

/// What one frame says about the inside of the bacteria.
#[derive(Clone, Debug, PartialEq)]
pub struct BacteriaContents {
    /// The frame's step.
    pub step: u64,
    /// Solvent and polymer beads deeper than [`INSIDE_DEPTH`] below the surface of some
    /// bacterium: beads that have entered it.
    pub inside: usize,
    /// Solvent beads per bin of their signed distance s = d − R from each bacterium's surface
    /// (a bead near two bacteria counts for each), bins of [`SURFACE_PROFILE_BIN`] from s = −R.
    pub solvent_by_distance: Vec<u64>,
}

/// [`BacteriaContents`] of every frame of a trajectory whose bacteria are sphero-cylinders of
/// radius `radius` and cylinder length `length`. Each bacterium's axis is the principal axis of
/// least inertia of its beads, through their centre, in each frame.
pub fn bacteria_contents(path: &Path, radius: f64, length: f64) -> Result<Vec<BacteriaContents>> {
    let gsd = GsdReader::open(path).with_context(|| format!("opening {}", path.display()))?;
    let bins = ((radius + SURFACE_PROFILE_REACH) / SURFACE_PROFILE_BIN).round() as usize;
    let half = 0.5 * length;
    let mut out = Vec::new();
    for f in 0..gsd.frames() {
        let Particles { step, l, tilt_xz, typeid, body, pos, image } = particles(&gsd, path, f)?;
        let n = typeid.len();
        let mut pbox =
            biofilm_engine::PeriodicBox::new(l, 0.0).with_context(|| format!("{}: frame {f}", path.display()))?;
        // GSD's xz tilt is the Lees–Edwards offset over Lz: the strain.
        pbox.set_shear(tilt_xz, 0.0);
        let wrapped = |i: usize| -> [f64; 3] { std::array::from_fn(|k| pos[3 * i + k] as f64) };
        let mut members: Vec<Vec<[f64; 3]>> = Vec::new();
        for i in (0..n).filter(|&i| body[i] >= 0) {
            let b = body[i] as usize;
            if members.len() <= b {
                members.resize(b + 1, Vec::new());
            }
            members[b].push(pbox.unwrap(wrapped(i), std::array::from_fn(|k| image[3 * i + k])));
        }
        // Each bacterium's axis segment: its centre and unit axis.
        let mut axes = Vec::new();
        for (b, m) in members.iter().enumerate() {
            let body = biofilm_engine::RigidBody::new((0..m.len() as u32).collect(), m, &vec![1.0; m.len()])
                .with_context(|| format!("{}: frame {f}, bacterium {b}", path.display()))?;
            let k = (0..3).min_by(|&x, &y| body.inertia[x].total_cmp(&body.inertia[y])).unwrap_or(0);
            let rot = biofilm_engine::rigid::rotation_matrix(body.quat);
            axes.push((body.com, [rot[0][k], rot[1][k], rot[2][k]]));
        }
        let mut contents = BacteriaContents { step, inside: 0, solvent_by_distance: vec![0; bins] };
        for i in 0..n {
            let kind = typeid[i];
            if body[i] >= 0 || (kind != u32::from(types::SOLVENT) && kind != u32::from(types::POLYMER)) {
                continue;
            }
            let r = wrapped(i);
            let mut entered = false;
            for (com, u) in &axes {
                let d = pbox.minimum_image(std::array::from_fn(|k| r[k] - com[k]));
                let e = point_segment(d, *u, half);
                entered |= e <= radius - INSIDE_DEPTH;
                if kind == u32::from(types::SOLVENT) {
                    let bin = ((e / SURFACE_PROFILE_BIN).floor()) as usize;
                    if let Some(c) = contents.solvent_by_distance.get_mut(bin) {
                        *c += 1;
                    }
                }
            }
            contents.inside += usize::from(entered);
        }
        out.push(contents);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use biofilm_analysis::network;
    use biofilm_engine::gsd::GsdWriter;
    use biofilm_engine::{BondType, ParticleType, PeriodicBox, System};

    const L: f64 = 6.0;

    /// Builds a system from unwrapped positions (the engine wraps them and counts images):
    /// chains of polymer beads along the given points, shell beads of body 0, and crosslinks
    /// `(bond type, tag, tag)`; writes it as one GSD frame and reads back its network.
    fn network_of(chains: &[Vec<[f64; 3]>], shell: &[[f64; 3]], links: &[(u16, u32, u32)]) -> Network {
        let types = ["S", "P", "B", "BS"].iter().map(|n| ParticleType { name: (*n).into(), mass: 1.0 }).collect();
        let mut sys = System::new(PeriodicBox::cubic(L, 2.0).unwrap(), types).unwrap();
        for name in bond_kind::NAMES {
            sys.bonds.add_type(name, BondType::harmonic(30.0, 0.5)).unwrap();
        }
        for chain in chains {
            let mut prev = None;
            for &r in chain {
                let t = sys.add_particle(r, types::POLYMER).unwrap();
                if let Some(p) = prev {
                    sys.bonds.add(p, t, bond_kind::BACKBONE).unwrap();
                }
                prev = Some(t);
            }
        }
        for &r in shell {
            let t = sys.add_particle(r, types::STICKY).unwrap();
            let i = sys.particles.index_of(t);
            sys.particles.body[i] = 0;
        }
        for &(kind, a, b) in links {
            sys.bonds.add(a, b, kind).unwrap();
        }
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let path = std::env::temp_dir().join(format!("biofilm-net-{}-{nanos}.gsd", std::process::id()));
        let mut gsd = GsdWriter::create(&path, "test").unwrap();
        gsd.write_frame(7, &sys, &bond_kind::NAMES).unwrap();
        let (step, net) = last_frame_network(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(step, 7);
        net
    }

    #[test]
    fn beads_inside_a_bacterium_are_counted_and_the_solvent_binned_by_distance() {
        // A shell of radius 1.5 and cylinder 2 along x at the centre of a box of 8, tilted
        // (the frame's axis is found from the beads); solvent on the axis (inside), 0.275 below
        // the surface (not deep enough to count) and 1.225 outside it, and a polymer bead in a
        // cap (inside). Distances mid-bin: the frame's positions are f32.
        let types = ["S", "P", "B", "BS"].iter().map(|n| ParticleType { name: (*n).into(), mass: 1.0 }).collect();
        let mut sys = System::new(PeriodicBox::cubic(8.0, 2.0).unwrap(), types).unwrap();
        for name in bond_kind::NAMES {
            sys.bonds.add_type(name, BondType::harmonic(30.0, 0.5)).unwrap();
        }
        let u = [0.8, 0.6, 0.0];
        let w = [0.0, 0.0, 1.0];
        let at = |along: f64, off: f64| -> [f64; 3] { std::array::from_fn(|k| 4.0 + along * u[k] + off * w[k]) };
        for p in biofilm_engine::setup::spherocylinder_shell(1.5, 2.0, 200) {
            // The shell is built along z: z → u, x → w.
            let r = std::array::from_fn(|k| 4.0 + p[2] * u[k] + p[0] * w[k] + p[1] * [0.6, -0.8, 0.0][k]);
            let t = sys.add_particle(r, types::BACTERIUM).unwrap();
            let i = sys.particles.index_of(t);
            sys.particles.body[i] = 0;
        }
        sys.add_particle(at(0.3, 0.0), types::SOLVENT).unwrap();
        sys.add_particle(at(-0.5, 1.225), types::SOLVENT).unwrap();
        sys.add_particle(at(0.0, 2.725), types::SOLVENT).unwrap();
        sys.add_particle(at(1.6, 0.2), types::POLYMER).unwrap();
        let path = std::env::temp_dir().join(format!("biofilm-contents-{}.gsd", std::process::id()));
        GsdWriter::create(&path, "test").unwrap().write_frame(3, &sys, &bond_kind::NAMES).unwrap();
        let c = bacteria_contents(&path, 1.5, 2.0).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!((c.len(), c[0].step, c[0].inside), (1, 3, 2));
        let bin = |e: f64| (e / SURFACE_PROFILE_BIN).floor() as usize;
        let hist = &c[0].solvent_by_distance;
        assert_eq!(hist.iter().sum::<u64>(), 3, "the three solvent beads, the polymer bead not");
        for e in [0.0, 1.225, 2.725] {
            assert_eq!(hist[bin(e)], 1, "a solvent bead at {e} from the axis");
        }
    }

    #[test]
    fn a_frame_with_a_short_box_is_an_error() {
        // Found by the `gsd` fuzz target (fuzz/regressions/gsd/empty-box.gsd): a frame whose
        // configuration/box chunk holds fewer than three values was indexed out of bounds.
        let types = ["S", "P", "B", "BS"].iter().map(|n| ParticleType { name: (*n).into(), mass: 1.0 }).collect();
        let mut sys = System::new(PeriodicBox::cubic(L, 2.0).unwrap(), types).unwrap();
        for name in bond_kind::NAMES {
            sys.bonds.add_type(name, BondType::harmonic(30.0, 0.5)).unwrap();
        }
        sys.add_particle([1.0, 1.0, 1.0], types::SOLVENT).unwrap();
        let path = std::env::temp_dir().join(format!("biofilm-net-short-box-{}.gsd", std::process::id()));
        GsdWriter::create(&path, "test").unwrap().write_frame(7, &sys, &bond_kind::NAMES).unwrap();
        // Set N = 0 in the index entry of configuration/box (name id 1): an empty chunk.
        let mut bytes = std::fs::read(&path).unwrap();
        let index = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
        let entry = (index..).step_by(32).find(|&e| u16::from_le_bytes([bytes[e + 28], bytes[e + 29]]) == 1).unwrap();
        bytes[entry + 8..entry + 16].copy_from_slice(&0u64.to_le_bytes());
        std::fs::write(&path, bytes).unwrap();
        let e = format!("{:#}", last_frame_network(&path).unwrap_err());
        std::fs::remove_file(&path).unwrap();
        assert!(e.contains("frame 0 has a configuration/box of 0 values"), "{e}");
    }

    fn along_x(x0: f64, y: f64, z: f64) -> Vec<[f64; 3]> {
        (0..4).map(|k| [x0 + 0.7 * k as f64, y, z]).collect()
    }

    #[test]
    fn two_chains_around_the_box_percolate() {
        // Chain 0 (tags 0–3) from x = 0.5 to 2.6, chain 1 (tags 4–7) from 3.1 to 5.2; crosslinks
        // 3–4 inside the box and 7–0 through the boundary close a ring around x.
        let net = network_of(&[along_x(0.5, 1.0, 1.0), along_x(3.1, 1.0, 1.0)], &[], &[(1, 3, 4), (1, 7, 0)]);
        let s = network::analyze(&net).unwrap();
        assert_eq!((s.chains, s.crosslinks_pp, s.clusters), (2, 2, 1));
        assert_eq!((s.largest.span_dimension, s.largest.spans_axis), (1, [true, false, false]));
    }

    #[test]
    fn a_loop_across_the_boundary_does_not_percolate() {
        // Two parallel chains crossing the boundary at x = L (their wrapped beads sit at both
        // ends of the box), chain 0 moreover one image up in z, crosslinked at both ends; chain
        // 1 is held by a bacterium on both sides of the boundary through two sticky beads that
        // lie on one side. Each loop closes on itself only if the nodes' insides are unwrapped
        // with their image counts (the chains' wrapped beads are a box length apart).
        let shell = [[5.5, 2.0, 1.0], [5.9, 2.0, 1.0]];
        let net = network_of(
            &[along_x(5.0, 1.0, 1.0 + L), along_x(5.0, 1.5, 1.0)],
            &shell,
            &[(1, 0, 4), (1, 3, 7), (2, 5, 8), (2, 6, 9)],
        );
        let s = network::analyze(&net).unwrap();
        assert_eq!((s.chains, s.bacteria, s.crosslinks_pp, s.crosslinks_pb), (2, 1, 2, 2));
        assert_eq!((s.clusters, s.largest.chains, s.largest.bacteria), (1, 2, 1));
        assert_eq!((s.anchored_bacteria, s.bridging_chains), (1, 0));
        assert_eq!((s.largest.span_dimension, s.percolating_clusters), (0, 0));
    }
}
