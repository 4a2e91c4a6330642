//! A run killed after a checkpoint (and after writing more output past it) and resumed writes
//! exactly what an uninterrupted run writes.

use crate::common;

use biofilm_model::config::Config;
use biofilm_model::runner;
use std::path::Path;

fn config() -> Config {
    let mut c = Config { run: biofilm_model::config::Run::classic(), ..Config::default() };
    c.bx.length = 12.0;
    c.bacteria.count = 2;
    c.polymers.chains = 8;
    c.polymers.length = 20;
    c.run.equilibration = 2.0;
    c.run.production = 12.0;
    c.run.checkpoint_every = 4.0;
    c.run.trajectory_every = 2.0;
    c.run.thermo_every = 0.5;
    c.crosslinks.tau_g = 0.5;
    c
}

#[test]
fn killed_and_resumed_run_matches_an_uninterrupted_one() {
    let dir = common::fresh("resume-test");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let c = config();
    let mut quiet = |_: runner::Report| {};
    let full = runner::run(&c, &a, false, None, &mut quiet).unwrap().expect("finished");
    // Killed 3.37 τ0 after the checkpoint at t = 8 τ0: output beyond the checkpoint exists.
    assert!(runner::run(&c, &b, false, Some(1137), &mut quiet).unwrap().is_none());
    refuses_a_damaged_checkpoint(&c, &b);
    let resumed = runner::run(&c, &b, true, None, &mut quiet).unwrap().expect("finished");
    for f in ["timeseries.csv", "events.csv", "trajectory.gsd"] {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} differs");
    }
    assert!(full.events_created > 0);
    assert_eq!((full.steady.n_pp.mean, full.steady.n_pb.mean), (resumed.steady.n_pp.mean, resumed.steady.n_pb.mean));
    // A finished directory is not overwritten by a new run.
    assert!(runner::run(&c, &a, false, None, &mut quiet).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A checkpoint altered in one digit, or cut short, is refused with a message naming the file;
/// the intact one is left as it was.
fn refuses_a_damaged_checkpoint(c: &Config, dir: &Path) {
    let path = dir.join("checkpoint.json");
    let intact = std::fs::read_to_string(&path).unwrap();
    // A digit of the velocity of a particle deep inside the state, changed.
    let (at, _) = intact.match_indices("\"vel\":[").nth(500).expect("particle velocities");
    let at = at + intact[at..].find(|ch: char| ch.is_ascii_digit()).unwrap();
    let digit = intact.as_bytes()[at];
    let mut altered = intact.clone().into_bytes();
    altered[at] = if digit == b'9' { b'8' } else { digit + 1 };
    for (damaged, says) in [(altered, "is corrupt"), (intact.as_bytes()[..intact.len() / 2].to_vec(), "not a complete")]
    {
        std::fs::write(&path, damaged).unwrap();
        let e = runner::run(c, dir, true, None, &mut |_| {}).expect_err("a damaged checkpoint was accepted");
        let text = format!("{e:#}");
        assert!(text.contains(says) && text.contains("checkpoint.json"), "{text}");
    }
    std::fs::write(&path, intact).unwrap();
}

/// The one kinetics schedule as a run applies it: windows at every multiple of τ_G from the
/// first step on, equilibration included (the `paper` scheme logs its events at the window's
/// time), and the summary counts every event the log holds.
#[test]
fn crosslinks_run_from_the_first_window_on() {
    let dir = common::fresh("schedule-test");
    let mut c = config();
    c.run.production = 4.0;
    c.run.thermo_every = 0.1;
    c.crosslinks.scheme = biofilm_model::config::Scheme::Paper;
    c.crosslinks.events_per_window = 5;
    let summary = runner::run(&c, &dir, false, None, &mut |_| {}).unwrap().expect("finished");
    let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    let times: Vec<f64> = events.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(times.len(), summary.events_created + summary.events_broken + summary.events_forced);
    // Per channel, the same events.
    let (pp, pb) = (summary.events_pp, summary.events_pb);
    assert_eq!((pp.created + pb.created, pp.broken + pb.broken), (summary.events_created, summary.events_broken));
    assert_eq!(pp.forced + pb.forced, summary.events_forced);
    let forced_pb = events.lines().filter(|l| l.contains(",Forced,") && l.contains(",pb,")).count();
    assert_eq!(pb.forced, forced_pb, "{events}");
    // Windows at 0.5, 1.0, …, 6.0: 12 of them, 5 events each (fewer only if nothing is eligible).
    let windows: std::collections::BTreeSet<u64> = times.iter().map(|t| (t / 0.5).round() as u64).collect();
    assert!(times.iter().all(|t| ((t / 0.5).round() * 0.5 - t).abs() < 1e-9), "an event off the window times");
    assert_eq!(windows.first(), Some(&1), "the first window is at τ_G");
    assert_eq!(windows.iter().filter(|&&w| w <= 4).count(), 4, "windows in equilibration (t ≤ 2): {windows:?}");
    assert_eq!(windows.last(), Some(&12));
    std::fs::remove_dir_all(&dir).unwrap();
}
