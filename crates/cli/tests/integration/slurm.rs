//! `biofilm sweep --emit-slurm` on a real Slurm scheduler: a small sweep (two points × two
//! replicas, a few seconds a run) is emitted as a job array, submitted with `sbatch --wait`,
//! gathered with `biofilm sweep --collect`, and its tables are checked against the same sweep run
//! locally: `points.csv` identical, `results.csv` identical but for the wall-time column, and one
//! Slurm output file per array task.
//!
//! Needs a running cluster whose nodes see this machine's files (CI starts a one-node cluster on
//! localhost with `.ci/slurm/start.sh`), hence ignored by default:
//! `cargo test --release -p biofilm-cli --test integration slurm:: -- --ignored`.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

const SPEC: &str = r#"
[sweep]
replicas = 2
seed = 3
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
"run.production" = 10.0
"run.thermo_every" = 0.25
"run.trajectory_every" = 5.0
"run.checkpoint_every" = 2.0
"crosslinks.tau_g" = 0.5
[grid]
"bacteria.sticky_fraction" = [0.1, 0.6]
"#;
const POINTS: usize = 2;
const REPLICAS: usize = 2;
/// How long the job array may take from submission to its last task's end.
const JOB_LIMIT: Duration = Duration::from_secs(240);

fn text(o: &Output) -> String {
    format!("stdout:\n{}\nstderr:\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs a command to its end; panics with its output when it fails.
fn ok(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap_or_else(|e| panic!("{cmd:?} did not start: {e}"));
    assert!(o.status.success(), "{cmd:?} failed ({}):\n{}", o.status, text(&o));
    o
}

/// A command's output for a failure message (its error, if it does not run).
fn show(program: &str, args: &[&str]) -> String {
    match Command::new(program).args(args).output() {
        Ok(o) => format!("$ {program} {}\n{}", args.join(" "), text(&o)),
        Err(e) => format!("$ {program} {}: {e}", args.join(" ")),
    }
}

/// The first `head` and the last `tail` lines of a file (an error comes first, a backtrace after).
fn excerpt(path: &Path, head: usize, tail: usize) -> String {
    let t = fs::read_to_string(path).unwrap_or_else(|e| format!("({e})"));
    let all: Vec<&str> = t.lines().collect();
    let shown = if all.len() <= head + tail {
        all.join("\n")
    } else {
        format!("{}\n[…]\n{}", all[..head].join("\n"), all[all.len() - tail..].join("\n"))
    };
    format!("---- {}\n{shown}", path.display())
}

/// The job id that `sbatch --parsable` wrote into `out/sbatch.stdout` (`ID` or `ID;cluster`).
fn job_id(out: &Path) -> Option<String> {
    let t = fs::read_to_string(out.join("sbatch.stdout")).ok()?;
    let id = t.trim().split(';').next()?.to_string();
    (!id.is_empty() && id.bytes().all(|c| c.is_ascii_digit())).then_some(id)
}

/// What the job and the scheduler left behind, for a failure message.
fn diagnostics(out: &Path) -> String {
    let mut d = vec![format!("(the sweep directory {} is kept)", out.display())];
    d.push(excerpt(&out.join("sbatch.stdout"), 0, 20));
    d.push(excerpt(&out.join("sbatch.stderr"), 0, 20));
    let mut task_logs: Vec<PathBuf> = fs::read_dir(out)
        .map(|r| r.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "out")).collect())
        .unwrap_or_default();
    task_logs.sort();
    d.extend(task_logs.iter().map(|p| excerpt(p, 20, 5)));
    d.push(show("sinfo", &["-N", "-l"]));
    d.push(show("squeue", &["-a", "-l"]));
    match job_id(out) {
        Some(id) => d.push(show("scontrol", &["show", "job", &id])),
        None => d.push(show("scontrol", &["show", "job"])),
    }
    for log in ["/var/log/slurm/slurmctld.log", "/var/log/slurm/slurmd.log"] {
        d.push(excerpt(Path::new(log), 0, 30));
    }
    d.join("\n")
}

/// `results.csv` without its last column (the wall time, which differs between sittings).
fn results_without_wall(dir: &Path) -> Vec<String> {
    let text = fs::read_to_string(dir.join("results.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// The child's exit status, or none if it runs past `limit`.
fn wait_until(child: &mut std::process::Child, limit: Duration) -> Option<ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Some(status) = child.try_wait().expect("waiting for sbatch") {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    None
}

#[test]
#[ignore = "needs a running Slurm cluster: .ci/slurm/start.sh"]
fn emitted_job_array_gives_the_tables_of_a_local_sweep() {
    let exe = env!("CARGO_BIN_EXE_biofilm");
    let sinfo = Command::new("sinfo").args(["-h", "-o", "%T"]).output();
    match &sinfo {
        Ok(o) if o.status.success() && !o.stdout.is_empty() => {}
        _ => panic!("no Slurm cluster answers `sinfo` ({sinfo:?}); start one with .ci/slurm/start.sh"),
    }
    let root = std::env::temp_dir().join(format!("biofilm-slurm-test-{}", std::process::id()));
    let _ = fs::remove_dir_all(&root);
    fs::create_dir_all(&root).unwrap();
    let root = fs::canonicalize(root).unwrap();
    let spec = root.join("spec.toml");
    fs::write(&spec, SPEC).unwrap();
    let (a, b) = (root.join("slurm"), root.join("local"));

    // The job array: emitted, submitted, waited for (bounded), gathered.
    let o = ok(Command::new(exe).arg("sweep").arg(&spec).arg("--out").arg(&a).arg("--emit-slurm"));
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("({POINTS} array tasks)")), "{}", text(&o));
    let script = a.join("sweep.slurm");
    // The script as emitted; only its job name is set here, so that a timeout cancels this job
    // alone. It runs from `root`, but calls the binary and the sweep by absolute path.
    let job_name = format!("biofilm-test-{}", std::process::id());
    let started = Instant::now();
    let mut sbatch = Command::new("sbatch")
        .args(["--parsable", "--wait", "--job-name", &job_name])
        .arg(&script)
        .current_dir(&root)
        .stdout(Stdio::from(fs::File::create(a.join("sbatch.stdout")).unwrap()))
        .stderr(Stdio::from(fs::File::create(a.join("sbatch.stderr")).unwrap()))
        .spawn()
        .expect("sbatch runs");
    let Some(status) = wait_until(&mut sbatch, JOB_LIMIT) else {
        let d = diagnostics(&a);
        let _ = Command::new("scancel").args(["--name", &job_name]).status();
        let _ = sbatch.kill();
        let _ = sbatch.wait();
        panic!("the job array {job_name} did not finish within {JOB_LIMIT:?} (cancelled):\n{d}");
    };
    assert!(status.success(), "sbatch --wait {} ended with {status}:\n{}", script.display(), diagnostics(&a));
    eprintln!("job array done in {:.1} s", started.elapsed().as_secs_f64());
    let job_id = job_id(&a).unwrap_or_else(|| panic!("no job id from sbatch --parsable:\n{}", diagnostics(&a)));
    for k in 0..POINTS {
        let log = a.join(format!("slurm-{job_id}_{k}.out"));
        assert!(log.exists(), "no output file {} of array task {k}:\n{}", log.display(), diagnostics(&a));
    }
    assert!(!a.join("results.csv").exists(), "an array task wrote the tables");
    let o = ok(Command::new(exe).args(["sweep", "--collect"]).arg(&a));
    let runs = POINTS * REPLICAS;
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("{runs} of {runs} runs finished")), "{}", text(&o));

    // The same sweep, locally.
    ok(Command::new(exe).arg("sweep").arg(&spec).arg("--out").arg(&b).arg("--quiet"));

    let rows = results_without_wall(&a);
    assert_eq!(rows.len(), 1 + runs, "header and one row per run:\n{}", rows.join("\n"));
    assert_eq!(rows, results_without_wall(&b), "results.csv (but wall time) of the Slurm and local sweeps");
    assert_eq!(
        fs::read_to_string(a.join("points.csv")).unwrap(),
        fs::read_to_string(b.join("points.csv")).unwrap(),
        "points.csv of the Slurm and local sweeps"
    );
    fs::remove_dir_all(&root).unwrap();
}
