//! Faults a long study meets, injected into the real binary: `kill -9` at random moments of a
//! sweep of a dozen points — inside runs, and in the middle of checkpoint and table writes
//! (`BIOFILM_ABORT_AT_WRITE`, see `biofilm_model::fault`) — many times over, after which the
//! finished sweep has the tables of one never interrupted; and a full disk (a small tmpfs as
//! `--out`), which ends the run with a message naming the file and leaves every finished file
//! intact, so that the run resumes once there is room.

use biofilm_engine::gsd::GsdReader;
use biofilm_model::config::Config;
use biofilm_model::run_loop::Checkpoint;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const SWEEP: &str = r#"
[sweep]
replicas = 1
seed = 11
threads_per_run = 1
[set]
"run.integrator" = "velocity-verlet"
"run.dt" = 0.01
"run.bond_substeps" = 1
"run.skin" = 0.3
"box.length" = 10.0
"bacteria.count" = 1
"polymers.chains" = 4
"polymers.length" = 20
"run.equilibration" = 1.0
"run.production" = 8.0
"run.thermo_every" = 0.25
"run.trajectory_every" = 4.0
"run.checkpoint_every" = 1.0
"crosslinks.tau_g" = 0.5
[grid]
"bacteria.sticky_fraction" = [0.1, 0.4, 0.7]
"crosslinks.e_pb" = [2.0, 3.0, 4.0, 5.0]
"#;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biofilm-faults-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

fn biofilm() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_biofilm"));
    c.env_remove("BIOFILM_ABORT_AT_WRITE");
    c
}

fn sweep(spec: &Path, out: &Path) -> Command {
    let mut c = biofilm();
    c.args(["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "2", "--quiet"]);
    c
}

fn check(out: Output, what: &str) {
    assert!(out.status.success(), "{what} failed: {}", String::from_utf8_lossy(&out.stderr));
}

/// The sweep's tables, but for the wall-time column of `results.csv` (its last), which records
/// how long each run took in this sitting.
fn tables(dir: &Path) -> (Vec<String>, String) {
    let results = fs::read_to_string(dir.join("results.csv")).unwrap();
    let rows = results.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect();
    (rows, fs::read_to_string(dir.join("points.csv")).unwrap())
}

/// SplitMix64: a fixed-seed source for the kill schedule.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[test]
fn a_sweep_killed_many_times_ends_with_the_tables_of_an_unbroken_one() {
    let root = scratch("kills");
    fs::create_dir_all(&root).unwrap();
    let spec = root.join("sweep.toml");
    fs::write(&spec, SWEEP).unwrap();
    let (whole, broken) = (root.join("whole"), root.join("broken"));
    let started = Instant::now();
    check(sweep(&spec, &whole).output().unwrap(), "the unbroken sweep");
    let unbroken_s = started.elapsed().as_secs_f64();

    // Sittings of the sweep, each ended by a fault, until one gets to the end of it.
    let mut rng = 2026u64;
    let (mut killed, mut aborted) = (Vec::new(), Vec::new());
    for round in 0.. {
        assert!(round < 300, "the sweep never finished: killed at {killed:?} ms, aborted in writes {aborted:?}");
        let mut c = sweep(&spec, &broken);
        c.stdout(Stdio::null()).stderr(Stdio::null());
        let finished = if round % 2 == 1 {
            // Abort inside one of the first atomic writes of this sitting (checkpoints,
            // summaries, a run's config, the sweep's own files), cut half-way.
            let n = 1 + splitmix(&mut rng) % 12;
            let ok = c.env("BIOFILM_ABORT_AT_WRITE", n.to_string()).status().unwrap().success();
            if !ok {
                aborted.push(n);
            }
            ok
        } else {
            // kill -9 at a random moment of the first quarter of an unbroken sweep's duration.
            let after = Duration::from_secs_f64(0.25 * unbroken_s * (splitmix(&mut rng) % 1000) as f64 / 1000.0);
            let mut child = c.spawn().unwrap();
            std::thread::sleep(after);
            let running = child.try_wait().unwrap().is_none();
            if running {
                child.kill().unwrap();
                killed.push(after.as_millis());
            }
            let status = child.wait().unwrap();
            !running && status.success()
        };
        if finished {
            break;
        }
    }
    eprintln!("faults that landed: killed at {killed:?} ms, aborted in writes {aborted:?}");
    assert!(
        killed.len() >= 3 && aborted.len() >= 3,
        "too few faults landed: killed at {killed:?} ms, aborted in writes {aborted:?}"
    );
    // Every run has finished: the first two atomic writes of a sitting are now the tables.
    for n in ["1", "2"] {
        let status = sweep(&spec, &broken).env("BIOFILM_ABORT_AT_WRITE", n).stderr(Stdio::null()).status().unwrap();
        assert!(!status.success(), "no abort in table write {n}");
    }
    check(sweep(&spec, &broken).output().unwrap(), "the final sitting");
    let (a, b) = (tables(&whole), tables(&broken));
    assert_eq!(a.0.len(), 13, "a header and 12 runs");
    assert_eq!(a, b, "killed at {killed:?} ms, aborted in writes {aborted:?}");
    fs::remove_dir_all(&root).unwrap();
}

/// A tmpfs mounted on a directory for the duration of a test; unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Result<Self, String> {
        fs::create_dir_all(dir).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs", dir.to_str().unwrap()])
            .output()
            .map_err(|e| e.to_string())?;
        if out.status.success() {
            Ok(Self(dir.to_path_buf()))
        } else {
            Err(String::from_utf8_lossy(&out.stderr).into())
        }
    }

    fn resize(&self, size: &str) {
        let out = Command::new("mount")
            .args(["-o", &format!("remount,size={size}"), self.0.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success(), "remount: {}", String::from_utf8_lossy(&out.stderr));
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

const FULL_DISK_RUN: &str = r#"
[box]
length = 10.0
[bacteria]
count = 1
[polymers]
chains = 4
length = 20
[run]
integrator = "velocity-verlet"
dt = 0.01
bond_substeps = 1
skin = 0.3
equilibration = 1.0
production = 40.0
thermo_every = 0.25
trajectory_every = 2.0
checkpoint_every = 2.0
threads = 1
[crosslinks]
tau_g = 0.5
"#;

/// Where mounting needs a privilege this process lacks, the test runs itself again inside a new
/// user and mount namespace (`unshare --user --map-root-user --mount`), where it has it.
#[test]
fn a_full_disk_ends_the_run_with_a_message_and_keeps_what_was_finished() {
    let root = scratch("full-disk");
    let out_dir = root.join("out");
    let disk = match Tmpfs::mount(&out_dir, "1500k") {
        Ok(d) => d,
        Err(why) if std::env::var_os("BIOFILM_IN_UNSHARE").is_none() => {
            let status = Command::new("unshare")
                .args(["--user", "--map-root-user", "--mount", std::env::current_exe().unwrap().to_str().unwrap()])
                .args(["--exact", "a_full_disk_ends_the_run_with_a_message_and_keeps_what_was_finished"])
                .env("BIOFILM_IN_UNSHARE", "1")
                .status()
                .unwrap_or_else(|e| panic!("cannot mount a tmpfs ({why}) nor run unshare ({e})"));
            assert!(status.success(), "the test failed inside `unshare` (mount said: {why})");
            return;
        }
        Err(why) => panic!("cannot mount a tmpfs even in a user namespace: {why}"),
    };
    let config_path = root.join("run.toml");
    fs::write(&config_path, FULL_DISK_RUN).unwrap();
    let run =
        biofilm().args(["run", config_path.to_str().unwrap(), "--out"]).arg(&out_dir).arg("--quiet").output().unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the run filled no disk: {stderr}");
    let message = stderr.lines().find(|l| l.starts_with("error: ")).unwrap_or_else(|| panic!("no message: {stderr}"));
    assert!(message.contains("No space left on device") && message.contains(out_dir.to_str().unwrap()), "{stderr}");
    assert!(!stderr.contains("panicked") && !stderr.contains("backtrace"), "{stderr}");
    eprintln!("the full disk said: {message}");

    // What was finished is intact: the resolved config, the version, the last checkpoint, and
    // every frame whose write returned; no temporary file is left taking the space.
    let config = Config::from_toml(&fs::read_to_string(out_dir.join("config.toml")).unwrap()).unwrap();
    assert_eq!(config, Config::from_toml(FULL_DISK_RUN).unwrap());
    serde_json::from_str::<serde_json::Value>(&fs::read_to_string(out_dir.join("version.json")).unwrap()).unwrap();
    let ck = Checkpoint::read(&out_dir.join("checkpoint.json")).expect("the last checkpoint reads");
    assert!(ck.state.step() > 0);
    assert!(GsdReader::open(out_dir.join("trajectory.gsd")).unwrap().frames() >= 1);
    let leftovers: Vec<_> = fs::read_dir(&out_dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

    // With room again, the run resumes and finishes as a run that never met a full disk.
    disk.resize("64m");
    let resumed = biofilm().args(["run", "--resume"]).arg(&out_dir).arg("--quiet").output().unwrap();
    check(resumed, "the resumed run");
    let whole = root.join("whole");
    check(
        biofilm().args(["run", config_path.to_str().unwrap(), "--out"]).arg(&whole).arg("--quiet").output().unwrap(),
        "the unbroken run",
    );
    for f in ["timeseries.csv", "events.csv", "trajectory.gsd"] {
        assert!(fs::read(out_dir.join(f)).unwrap() == fs::read(whole.join(f)).unwrap(), "{f} differs");
    }
    drop(disk);
    fs::remove_dir_all(&root).unwrap();
}
