//! `biofilm render` end to end: a tiny run drawn as a PNG at its default place and size, as an
//! SVG and a strip, and the user's mistakes (a frame beyond the file, an unknown view, a bad
//! size) refused with a message naming what is allowed.

use crate::common::{self, temp_dir};
use std::path::Path;

const TINY: &str = r#"
[box]
length = 8.0
[bacteria]
count = 1
radius = 1.5
length = 2.0
beads = 150
sticky_fraction = 0.5
[polymers]
chains = 4
length = 20
[crosslinks]
tau_g = 0.5
[run]
integrator = "velocity-verlet"
dt = 0.01
bond_substeps = 1
skin = 0.3
equilibration = 1.0
production = 3.0
thermo_every = 0.1
trajectory_every = 1.0
checkpoint_every = 100.0
seed = 3
threads = 1
"#;

/// Exit success, stdout and stderr of `biofilm ARGS`.
fn biofilm(args: &[&str]) -> (bool, String, String) {
    let out = common::biofilm(args);
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.success(), text(&out.stdout), text(&out.stderr))
}

/// Width and height of a PNG file, from its IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "{}", path.display());
    let be = |o: usize| u32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn a_tiny_run_renders_and_bad_requests_are_refused() {
    let dir = temp_dir("render", "run");
    std::fs::write(dir.join("tiny.toml"), TINY).unwrap();
    let run = dir.join("run");
    let (ok, _, err) =
        biofilm(&["run", dir.join("tiny.toml").to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{err}");
    let r = run.to_str().unwrap();

    // Frames at t = 0, 1, …, 4: the last by default, in the run directory, 1200x900.
    let (ok, out, err) = biofilm(&["render", r]);
    assert!(ok, "{err}");
    let png = run.join("render-frame4.png");
    assert_eq!(out.trim(), png.to_str().unwrap());
    assert_eq!(png_size(&png), (1200, 900));

    let svg = dir.join("frame.svg");
    let gsd = run.join("trajectory.gsd");
    let (ok, _, err) =
        biofilm(&["render", gsd.to_str().unwrap(), "--frame", "-5", "--view", "z", "--out", svg.to_str().unwrap()]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("<circle") && text.contains("t = 0.0 τ0"), "{text:.300}");

    let (ok, out, err) = biofilm(&["render", r, "--strip", "3", "--size", "300x250"]);
    assert!(ok, "{err}");
    assert_eq!(png_size(Path::new(out.trim())), (900, 250));

    for (args, want) in [
        (vec!["--frame", "5"], "frame 5 is beyond"),
        (vec!["--frame", "-6"], "has 5 frame(s): give 0 to 4, or -5 to -1"),
        (vec!["--view", "w"], "the view is one of x, y, z or oblique"),
        (vec!["--size", "1200"], "expected WIDTHxHEIGHT"),
        (vec!["--size", "50x50"], "each side must be 200 to 16384 pixels"),
        (vec!["--strip", "6"], "the strip takes 1 to 5 frames"),
        (vec!["--out", "picture.jpg"], "must be png or svg"),
    ] {
        let (ok, _, err) = biofilm(&[&["render", r], args.as_slice()].concat());
        assert!(!ok && err.contains(want), "{args:?}: {err}");
    }
    let (ok, _, err) = biofilm(&["render", dir.join("none").to_str().unwrap()]);
    assert!(!ok && err.contains("no such file or directory"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
