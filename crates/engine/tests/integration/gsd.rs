//! GSD trajectories: frames read back as written (in tag order, in HOOMD's centred box), a file
//! can be continued, a writer killed mid-frame leaves every earlier frame readable, and
//! malformed files give errors, never panics.

use crate::common;

use biofilm_engine::gsd::{GsdReader, GsdWriter};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::{BondType, ParticleType, PeriodicBox, Settings, Simulation, System};
use std::io::ErrorKind;
use std::path::{Path, PathBuf};

const CHUNKS: [&str; 15] = [
    "configuration/step",
    "configuration/box",
    "configuration/dimensions",
    "particles/N",
    "particles/types",
    "particles/typeid",
    "particles/mass",
    "particles/body",
    "particles/position",
    "particles/velocity",
    "particles/image",
    "bonds/N",
    "bonds/types",
    "bonds/typeid",
    "bonds/group",
];

fn tmp(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("gsd-{name}-{}.gsd", std::process::id()))
}

fn names() -> Vec<String> {
    vec!["backbone".to_string()]
}

/// The polymer reference system (one chain of 100 in 648 beads) and its simulation.
fn polymer_sim() -> Simulation {
    let (sys, dpd) = FluidSpec::polymer(6.0, 1).build().unwrap();
    assert!(!sys.bonds.is_empty());
    Simulation::new(sys, dpd, Settings::default()).unwrap()
}

/// Swaps one bond for another, so that consecutive frames have different bond sets.
fn rewire(sys: &mut System, k: u32) {
    let b = sys.bonds.list()[0];
    sys.bonds.remove(b.a, b.b).unwrap();
    let (a, c) = (200 + 2 * k, 201 + 2 * k);
    if !sys.bonds.contains(a, c) {
        sys.bonds.add(a, c, 0).unwrap();
    }
}

/// Writes frames at steps 0, 10, 20, … from a fresh simulation.
fn write_polymer_frames(w: &mut GsdWriter, sim: &mut Simulation, n: u32) -> Vec<(u64, System)> {
    write_frames(w, sim, n, false)
}

/// Writes `n` frames 10 steps apart (running and rewiring bonds in between; before the first
/// one too if `run_first`) and returns the systems written.
fn write_frames(w: &mut GsdWriter, sim: &mut Simulation, n: u32, run_first: bool) -> Vec<(u64, System)> {
    let mut written = Vec::new();
    for k in 0..n {
        if k > 0 || run_first {
            sim.run(10).unwrap();
            rewire(&mut sim.system, k);
        }
        w.write_frame(sim.step(), &sim.system, &names()).unwrap();
        written.push((sim.step(), sim.system.clone()));
    }
    written
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Checks every chunk of `frame` against `sys` written at `step`.
fn check_frame(r: &GsdReader, frame: u64, step: u64, sys: &System, bond_names: &[String]) {
    let p = &sys.particles;
    let n = p.len();
    let l = sys.bx.lengths();
    assert_eq!(r.chunk_names(frame), CHUNKS, "frame {frame} must hold every chunk");
    assert_eq!(r.step(frame).unwrap(), Some(step));
    let bx = r.read_f32(frame, "configuration/box").unwrap().unwrap();
    assert_eq!(bx, vec![l[0] as f32, l[1] as f32, l[2] as f32, 0.0, 0.0, 0.0]);
    assert_eq!(r.read_u8(frame, "configuration/dimensions").unwrap().unwrap(), vec![3]);
    assert_eq!(r.read_u32(frame, "particles/N").unwrap().unwrap(), vec![n as u32]);
    let types: Vec<String> = sys.types.iter().map(|t| t.name.clone()).collect();
    assert_eq!(r.read_strings(frame, "particles/types").unwrap().unwrap(), types);
    let typeid = r.read_u32(frame, "particles/typeid").unwrap().unwrap();
    let mass = r.read_f32(frame, "particles/mass").unwrap().unwrap();
    let body = r.read_i32(frame, "particles/body").unwrap().unwrap();
    let pos = r.read_f32(frame, "particles/position").unwrap().unwrap();
    let vel = r.read_f32(frame, "particles/velocity").unwrap().unwrap();
    let img = r.read_i32(frame, "particles/image").unwrap().unwrap();
    assert_eq!((typeid.len(), mass.len(), body.len(), pos.len(), vel.len(), img.len()), (n, n, n, 3 * n, 3 * n, 3 * n));
    for t in 0..n {
        let i = p.index_of(t as u32);
        assert_eq!(typeid[t], p.kind[i] as u32, "typeid of tag {t}");
        assert_eq!(mass[t], sys.types[p.kind[i] as usize].mass as f32);
        assert_eq!(body[t], -1);
        for k in 0..3 {
            let (x, im) = (pos[3 * t + k], img[3 * t + k]);
            let half = 0.5 * l[k] as f32;
            assert!((-half..half).contains(&x), "tag {t}: coordinate {x} outside [-L/2, L/2)");
            // The engine's position shifted by −L/2, to f32 precision, with consistent images.
            let want = p.pos[i][k] - 0.5 * l[k] + p.image[i][k] as f64 * l[k];
            let got = x as f64 + im as f64 * l[k];
            assert!(close(got, want, 1e-6), "tag {t} axis {k}: unwrapped {got} vs {want}");
            assert!((im - p.image[i][k]).abs() <= 1, "tag {t}: image {im} vs {}", p.image[i][k]);
            if p.pos[i][k] >= 0.0 && p.pos[i][k] < l[k] && p.pos[i][k] < l[k] - 1e-5 {
                assert_eq!(im, p.image[i][k], "tag {t}: image changed for an inner position");
                assert!(close(x as f64, p.pos[i][k] - 0.5 * l[k], 1e-6));
            }
            assert_eq!(vel[3 * t + k], p.vel[i][k] as f32);
        }
    }
    let bonds = sys.bonds.list();
    assert_eq!(r.read_u32(frame, "bonds/N").unwrap().unwrap(), vec![bonds.len() as u32]);
    assert_eq!(r.read_strings(frame, "bonds/types").unwrap().unwrap(), bond_names);
    let bt = r.read_u32(frame, "bonds/typeid").unwrap().unwrap();
    let group = r.read_u32(frame, "bonds/group").unwrap().unwrap();
    assert_eq!(bt, bonds.iter().map(|b| b.kind as u32).collect::<Vec<_>>());
    assert_eq!(group, bonds.iter().flat_map(|b| [b.a, b.b]).collect::<Vec<_>>());
}

fn check_file(path: &Path, frames: &[(u64, System)]) {
    let r = GsdReader::open(path).unwrap();
    assert_eq!(r.frames(), frames.len() as u64);
    for (f, (step, sys)) in frames.iter().enumerate() {
        check_frame(&r, f as u64, *step, sys, &names());
    }
}

#[test]
fn frames_read_back_as_written() {
    let path = tmp("readback");
    let mut sim = polymer_sim();
    let mut w = GsdWriter::create(&path, "biofilm test").unwrap();
    assert_eq!(GsdReader::open(&path).unwrap().frames(), 0, "a new file opens with no frames");
    let frames = write_polymer_frames(&mut w, &mut sim, 3);
    assert_eq!(w.frames(), 3);
    drop(w);
    assert_ne!(frames[0].1.bonds.list(), frames[2].1.bonds.list());
    check_file(&path, &frames);
    let r = GsdReader::open(&path).unwrap();
    assert_eq!(r.application(), "biofilm test");
    assert_eq!(r.schema(), "hoomd");
    assert_eq!(r.schema_version(), (1, 4));
    assert_eq!(r.gsd_version(), (2, 1));
    assert_eq!(r.read_chunk(0, "particles/orientation").unwrap(), None);
    assert_eq!(r.read_chunk(3, "particles/position").unwrap(), None);
    let (ty, n, m, data) = r.read_chunk(1, "particles/position").unwrap().unwrap();
    assert_eq!((ty, n, m, data.len()), (9, 648, 3, 648 * 12));
    assert!(r.read_u32(0, "particles/position").is_err(), "typed reads check the element type");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn storage_order_does_not_change_the_output() {
    let (a, b) = (tmp("order-a"), tmp("order-b"));
    let (sys, _) = FluidSpec::polymer(6.0, 3).build().unwrap();
    let mut shuffled = sys.clone();
    let n = shuffled.particles.len() as u32;
    let order: Vec<u32> = (0..n).map(|k| (k * 7 + 3) % n).collect(); // 7 is coprime to 648
    shuffled.particles.permute(&order);
    assert_ne!(shuffled.particles.tag, sys.particles.tag);
    GsdWriter::create(&a, "t").unwrap().write_frame(5, &sys, &names()).unwrap();
    GsdWriter::create(&b, "t").unwrap().write_frame(5, &shuffled, &names()).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    check_file(&b, &[(5, shuffled)]);
    std::fs::remove_file(&a).unwrap();
    std::fs::remove_file(&b).unwrap();
}

#[test]
fn append_continues_a_file() {
    let path = tmp("append");
    let mut sim = polymer_sim();
    let mut frames = write_polymer_frames(&mut GsdWriter::create(&path, "t").unwrap(), &mut sim, 2);
    let mut w = GsdWriter::append(&path).unwrap();
    assert_eq!(w.frames(), 2);
    frames.extend(write_frames(&mut w, &mut sim, 2, true));
    drop(w);
    check_file(&path, &frames);
    assert_eq!(frames.iter().map(|f| f.0).collect::<Vec<_>>(), [0, 10, 20, 30]);

    // A file with no frames yet can be continued too.
    drop(GsdWriter::create(&path, "t").unwrap());
    let mut w = GsdWriter::append(&path).unwrap();
    assert_eq!(w.frames(), 0);
    w.write_frame(7, &sim.system, &names()).unwrap();
    check_file(&path, &[(7, sim.system.clone())]);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn append_keeping_drops_later_frames() {
    let path = tmp("keep");
    let mut sim = polymer_sim();
    let mut frames = write_polymer_frames(&mut GsdWriter::create(&path, "t").unwrap(), &mut sim, 4);
    let e = GsdWriter::append_keeping(&path, 5).err().expect("cannot keep more frames than exist");
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    let mut w = GsdWriter::append_keeping(&path, 2).unwrap();
    assert_eq!(w.frames(), 2);
    frames.truncate(2);
    w.write_frame(99, &sim.system, &names()).unwrap();
    frames.push((99, sim.system.clone()));
    drop(w);
    check_file(&path, &frames);

    let mut w = GsdWriter::append_keeping(&path, 0).unwrap();
    assert_eq!(GsdReader::open(&path).unwrap().frames(), 0);
    w.write_frame(1, &sim.system, &names()).unwrap();
    check_file(&path, &[(1, sim.system.clone())]);
    std::fs::remove_file(&path).unwrap();
}

/// A writer killed while writing frame 3: the header still describes two frames, and some
/// prefix of frame 3's bytes reached the disk. Every such file opens with exactly the first
/// two frames, and `append` continues it.
#[test]
fn killed_mid_frame_keeps_earlier_frames() {
    let path = tmp("killed");
    let crashed = tmp("killed-copy");
    let mut sim = polymer_sim();
    let mut w = GsdWriter::create(&path, "t").unwrap();
    let frames = write_polymer_frames(&mut w, &mut sim, 2);
    let before = std::fs::read(&path).unwrap();
    sim.run(10).unwrap();
    w.write_frame(sim.step(), &sim.system, &names()).unwrap();
    drop(w);
    let after = std::fs::read(&path).unwrap();
    assert!(after.len() > before.len());
    assert_ne!(after[..256], before[..256], "the header moved on");

    let cuts: Vec<usize> = (before.len()..=after.len()).step_by(97).chain([after.len() - 1, after.len()]).collect();
    for &cut in &cuts {
        // Either the spare index slots of frame 3 were written before the kill or not.
        let mut with_slots = after[..cut].to_vec();
        with_slots[..256].copy_from_slice(&before[..256]);
        let mut without_slots = before.clone();
        without_slots.extend_from_slice(&after[before.len()..cut]);
        for bytes in [with_slots, without_slots] {
            std::fs::write(&crashed, &bytes).unwrap();
            let r = GsdReader::open(&crashed).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
            assert_eq!(r.frames(), 2, "cut at {cut}");
            drop(r);
            if cut == cuts[cuts.len() / 2] || cut == after.len() {
                check_file(&crashed, &frames);
                let mut w = GsdWriter::append(&crashed).unwrap();
                assert_eq!(w.frames(), 2);
                assert_eq!(std::fs::metadata(&crashed).unwrap().len(), before.len() as u64, "garbage dropped");
                w.write_frame(sim.step(), &sim.system, &names()).unwrap();
                drop(w);
                let mut all = frames.clone();
                all.push((sim.step(), sim.system.clone()));
                check_file(&crashed, &all);
            }
        }
    }
    std::fs::remove_file(&path).unwrap();
    std::fs::remove_file(&crashed).unwrap();
}

/// A tiny system: four beads in a 3³ box, bonded in a chain.
fn tiny() -> System {
    let bx = PeriodicBox::cubic(3.0, 2.0).unwrap();
    let types = vec![ParticleType { name: "A".into(), mass: 1.0 }, ParticleType { name: "Bead".into(), mass: 2.5 }];
    let mut sys = System::new(bx, types).unwrap();
    let kind = sys.bonds.add_type("b", BondType::harmonic(1.0, 0.5)).unwrap();
    sys.bonds.add_type("other", BondType::harmonic(1.0, 0.5)).unwrap();
    for k in 0..4u32 {
        sys.add_particle([0.5 + 0.6 * k as f64, 1.0, 2.9], (k % 2) as u16).unwrap();
        if k > 0 {
            sys.bonds.add(k - 1, k, kind).unwrap();
        }
    }
    sys
}

#[test]
fn index_grows_over_many_frames() {
    let path = tmp("grow");
    let bond_names = vec!["b".to_string(), "other".to_string()];
    let mut sys = tiny();
    let mut w = GsdWriter::create(&path, "t").unwrap();
    let mut frames = Vec::new();
    for k in 0..100u64 {
        // Move one bead across the periodic boundary now and then.
        let i = sys.particles.index_of(2);
        sys.particles.pos[i][0] += 0.37;
        let p = &mut sys.particles;
        sys.bx.wrap(&mut p.pos[i], &mut p.image[i], &mut p.vel[i]);
        if k == 50 {
            for (a, b) in [(0, 1), (1, 2), (2, 3)] {
                sys.bonds.remove(a, b).unwrap();
            }
        }
        if k == 70 {
            sys.bonds.add(0, 3, 1).unwrap();
        }
        w.write_frame(3 * k, &sys, &bond_names).unwrap();
        frames.push((3 * k, sys.clone()));
    }
    drop(w);
    let r = GsdReader::open(&path).unwrap();
    assert_eq!(r.frames(), 100);
    for (f, (step, s)) in frames.iter().enumerate() {
        check_frame(&r, f as u64, *step, s, &bond_names);
    }
    assert_eq!(r.read_u32(60, "bonds/group").unwrap().unwrap(), Vec::<u32>::new());
    assert_eq!(r.read_chunk(60, "bonds/group").unwrap().unwrap().1, 0);
    assert_eq!(r.read_u32(80, "bonds/group").unwrap().unwrap(), vec![0, 3]);
    assert_eq!(r.read_strings(0, "particles/types").unwrap().unwrap(), ["A", "Bead"]);
    drop(r);

    let mut w = GsdWriter::append(&path).unwrap();
    for k in 100..105 {
        w.write_frame(3 * k, &sys, &bond_names).unwrap();
        frames.push((3 * k, sys.clone()));
    }
    drop(w);
    let r = GsdReader::open(&path).unwrap();
    assert_eq!(r.frames(), 105);
    for (f, (step, s)) in frames.iter().enumerate() {
        check_frame(&r, f as u64, *step, s, &bond_names);
    }
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn bad_bond_names_are_refused_and_the_file_stays_good() {
    let path = tmp("badnames");
    let sys = tiny();
    let mut w = GsdWriter::create(&path, "t").unwrap();
    w.write_frame(0, &sys, &["b", "other"]).unwrap();
    let e = w.write_frame(1, &sys, &["b"]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(e.to_string().contains("bond type names"), "{e}");
    w.write_frame(2, &sys, &["b", "other"]).unwrap();
    drop(w);
    let r = GsdReader::open(&path).unwrap();
    assert_eq!(r.frames(), 2);
    assert_eq!(r.step(1).unwrap(), Some(2));
    std::fs::remove_file(&path).unwrap();
}

fn expect_invalid(path: &Path, what: &str) {
    match GsdReader::open(path) {
        Ok(r) => panic!("{what}: opened with {} frames", r.frames()),
        Err(e) => {
            assert_eq!(e.kind(), ErrorKind::InvalidData, "{what}: {e}");
            assert!(e.to_string().contains("not a valid GSD file"), "{what}: {e}");
        }
    }
    assert!(GsdWriter::append(path).is_err(), "{what}: append must refuse it");
}

#[test]
fn truncated_files_give_errors_not_panics() {
    let path = tmp("trunc");
    let cut_path = tmp("trunc-cut");
    let mut sim = polymer_sim();
    let frames = write_polymer_frames(&mut GsdWriter::create(&path, "t").unwrap(), &mut sim, 3);
    let bytes = std::fs::read(&path).unwrap();
    let len = bytes.len();
    let cuts = (0..700).chain((0..len).step_by(len / 300)).chain(len - 700..len);
    let mut opened = 0;
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        match GsdReader::open(&cut_path) {
            // Only a cut through spare index slots leaves a valid file, with every frame.
            Ok(r) => {
                assert_eq!(r.frames(), 3, "cut at {cut}");
                opened += 1;
            }
            Err(e) => {
                assert_eq!(e.kind(), ErrorKind::InvalidData, "cut at {cut}: {e}");
                assert!(GsdWriter::append(&cut_path).is_err(), "cut at {cut}");
            }
        }
    }
    // This file ends with frame 3's data (its index entries went into spare slots), so every
    // cut loses something a frame needs.
    assert_eq!(opened, 0);
    check_file(&path, &frames);
    std::fs::remove_file(&path).unwrap();
    std::fs::remove_file(&cut_path).unwrap();
}

#[test]
fn damaged_files_give_errors_not_panics() {
    let path = tmp("damage");
    let bad = tmp("damage-bad");
    let mut sim = polymer_sim();
    write_polymer_frames(&mut GsdWriter::create(&path, "t").unwrap(), &mut sim, 2);
    let good = std::fs::read(&path).unwrap();
    let u64_at = |o: usize| u64::from_le_bytes(good[o..o + 8].try_into().unwrap()) as usize;
    let index = u64_at(8);
    let namelist_len = 64 * u64_at(32);
    let cases: Vec<(&str, usize, Vec<u8>)> = vec![
        ("bad magic", 0, vec![0; 8]),
        ("index beyond the end", 8, u64::MAX.to_le_bytes().to_vec()),
        ("huge index", 16, (u64::MAX / 16).to_le_bytes().to_vec()),
        ("empty index", 16, 0u64.to_le_bytes().to_vec()),
        ("namelist beyond the end", 24, (good.len() as u64).to_le_bytes().to_vec()),
        ("no namelist", 32, 0u64.to_le_bytes().to_vec()),
        ("file layer 3.0", 44, (3u32 << 16).to_le_bytes().to_vec()),
        ("chunk beyond the end", index + 32 + 16, (good.len() as u64 - 2).to_le_bytes().to_vec()),
        ("huge chunk", index + 8, u64::MAX.to_le_bytes().to_vec()),
        ("unknown type", index + 30, vec![99]),
        ("unknown name", index + 28, 999u16.to_le_bytes().to_vec()),
        ("nonzero flags", index + 31, vec![1]),
        ("unsorted index", index + 32, 5u64.to_le_bytes().to_vec()),
        ("frame past the index", index, u64::MAX.to_le_bytes().to_vec()),
        ("unterminated namelist", 256, vec![b'x'; namelist_len]),
    ];
    for (what, offset, value) in &cases {
        let mut b = good.clone();
        b[*offset..offset + value.len()].copy_from_slice(value);
        std::fs::write(&bad, &b).unwrap();
        expect_invalid(&bad, what);
    }
    std::fs::remove_file(&path).unwrap();
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn garbage_files_give_errors_not_panics() {
    let path = tmp("garbage");
    std::fs::write(&path, b"").unwrap();
    expect_invalid(&path, "empty file");
    std::fs::write(&path, b"not a trajectory\n").unwrap();
    expect_invalid(&path, "text");
    std::fs::write(&path, vec![0u8; 4096]).unwrap();
    expect_invalid(&path, "zeros");
    assert!(GsdReader::open(tmp("does-not-exist")).is_err());
    assert!(GsdWriter::append(tmp("does-not-exist")).is_err());

    // Random bytes behind a valid magic number and version, so the parser gets further.
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for round in 0..2000 {
        let len = 256 + (next() % 2048) as usize;
        let mut b: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        b[0..8].copy_from_slice(&0x65DF_65DF_65DF_65DFu64.to_le_bytes());
        b[44..48].copy_from_slice(&((2u32 << 16) | 1).to_le_bytes());
        // Small, plausible locations and sizes half of the time.
        if round % 2 == 0 {
            for (o, v) in
                [(8, 256 + next() % 1024), (16, 1 + next() % 40), (24, 256 + next() % 1024), (32, 1 + next() % 8)]
            {
                b[o..o + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        std::fs::write(&path, &b).unwrap();
        if let Ok(r) = GsdReader::open(&path) {
            // Whatever survived validation must read without panicking.
            for f in 0..r.frames() {
                for name in r.chunk_names(f).iter().map(|s| s.to_string()).collect::<Vec<_>>() {
                    r.read_chunk(f, &name).unwrap();
                }
            }
        }
    }
    std::fs::remove_file(&path).unwrap();
}

/// Under Lees–Edwards shear the box is written with the tilt xz = δ/Lz, and unwrapping a
/// frame's positions with HOOMD's box vectors (a3 = (xz·Lz, 0, Lz)) gives the engine's unwrapped
/// positions (minus L/2), also after the offset has wrapped past Lx.
#[test]
fn sheared_box_is_written_with_its_tilt() {
    let mut sim = common::sheared_solvent(8.0, 0.5, 1, 3);
    sim.run(300).unwrap();
    let sys = &sim.system;
    assert!(sys.bx.shear_offset() > 0.0 && sim.strain().0 > 1.0);
    let path = tmp("sheared");
    let mut w = GsdWriter::create(&path, "t").unwrap();
    w.write_frame(sim.step(), sys, &names()).unwrap();
    drop(w);
    let r = GsdReader::open(&path).unwrap();
    let bx = r.read_f32(0, "configuration/box").unwrap().unwrap();
    let l = sys.bx.lengths();
    assert_eq!(bx[4], (sys.bx.shear_offset() / l[2]) as f32);
    let pos = r.read_f32(0, "particles/position").unwrap().unwrap();
    let img = r.read_i32(0, "particles/image").unwrap().unwrap();
    let p = &sys.particles;
    let mut crossed = 0;
    for t in 0..p.len() {
        let i = p.index_of(t as u32);
        let want = sys.bx.unwrap(p.pos[i], p.image[i]);
        let (x, n) = (&pos[3 * t..3 * t + 3], &img[3 * t..3 * t + 3]);
        let got = [
            x[0] as f64 + n[0] as f64 * bx[0] as f64 + n[2] as f64 * (bx[4] * bx[2]) as f64,
            x[1] as f64 + n[1] as f64 * bx[1] as f64,
            x[2] as f64 + n[2] as f64 * bx[2] as f64,
        ];
        for k in 0..3 {
            assert!((got[k] - (want[k] - 0.5 * l[k])).abs() < 1e-3, "tag {t}: {got:?} vs {want:?}");
        }
        crossed += (n[2] != 0) as usize;
    }
    assert!(crossed > 50, "the test needs particles that crossed the sheared boundary ({crossed})");
}

/// Frame `k` of a tiny system whose bead 2 walks across the periodic boundary.
fn walking(k: u64) -> System {
    let mut sys = tiny();
    let i = sys.particles.index_of(2);
    sys.particles.pos[i][0] += 0.37 * k as f64;
    let p = &mut sys.particles;
    sys.bx.wrap(&mut p.pos[i], &mut p.image[i], &mut p.vel[i]);
    sys
}

fn write_walking(w: &mut GsdWriter, frames: std::ops::Range<u64>) {
    let bond_names = ["b", "other"];
    for k in frames {
        w.write_frame(3 * k, &walking(k), &bond_names).unwrap();
    }
}

/// A file continued after a kill — from a checkpoint older than its last frame, or with half a
/// frame written past it — ends with the bytes of one written without a break, wherever the
/// kill fell relative to the index's moves (it grows at 17, 34, 68 … frames of 15 chunks).
#[test]
fn resumed_files_have_the_bytes_of_an_unbroken_one() {
    let whole = tmp("unbroken");
    let mut w = GsdWriter::create(&whole, "t").unwrap();
    write_walking(&mut w, 0..120);
    drop(w);
    let expected = std::fs::read(&whole).unwrap();
    let path = tmp("resumed-bytes");
    for (written, keep) in [(0, 0), (3, 0), (5, 5), (20, 17), (18, 18), (40, 33), (70, 68), (119, 77), (120, 120)] {
        let mut w = GsdWriter::create(&path, "t").unwrap();
        write_walking(&mut w, 0..written);
        drop(w);
        let mut w = GsdWriter::append_keeping(&path, keep).unwrap();
        write_walking(&mut w, keep..120);
        drop(w);
        assert!(std::fs::read(&path).unwrap() == expected, "written {written}, kept {keep}: the bytes differ");
    }
    // Killed in the middle of frame 30: its data are in the file, the header does not count it.
    let mut w = GsdWriter::create(&path, "t").unwrap();
    write_walking(&mut w, 0..30);
    drop(w);
    let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
    std::io::Write::write_all(&mut f, &[7u8; 300]).unwrap();
    drop(f);
    let mut w = GsdWriter::append(&path).unwrap();
    write_walking(&mut w, 30..120);
    drop(w);
    assert!(std::fs::read(&path).unwrap() == expected, "continued after half a frame: the bytes differ");
    for p in [whole, path] {
        std::fs::remove_file(p).unwrap();
    }
}
