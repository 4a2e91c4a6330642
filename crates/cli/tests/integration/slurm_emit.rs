//! The SLURM scripts for MPI runs (issue 12), without a scheduler: `biofilm run --emit-slurm
//! --tasks N` and `biofilm sweep --emit-slurm --tasks-per-point N` ask for the tasks and start
//! each run on its ranks, and scripts of one task run as plain bash: the run's script runs it,
//! does nothing once it has finished; one sweep replica (`--point K --replica R`) runs alone.
//! `.ci/mpi/run.sh` runs a replica under mpirun; `tests/slurm.rs` submits job arrays to a real
//! scheduler.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const CONFIG: &str = "[box]\nlength = 8.0\n[bacteria]\ncount = 1\nradius = 1.0\nlength = 1.0\nbeads = 40\n\
                      [polymers]\nchains = 2\nlength = 10\n[run]\nintegrator = \"velocity-verlet\"\ndt = 0.01\nbond_substeps = 1\nskin = 0.3\nequilibration = 0.5\nproduction = 3.0\n\
                      thermo_every = 0.1\ntrajectory_every = 1.0\ncheckpoint_every = 1.0\nthreads = 1\n";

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
"box.length" = 8.0
"bacteria.count" = 1
"bacteria.radius" = 1.0
"bacteria.length" = 1.0
"bacteria.beads" = 40
"polymers.chains" = 2
"polymers.length" = 10
"run.equilibration" = 0.5
"run.production" = 3.0
"run.thermo_every" = 0.1
"run.trajectory_every" = 1.0
"run.checkpoint_every" = 1.0
[grid]
"bacteria.sticky_fraction" = [0.1, 0.6]
"#;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("biofilm-slurm-emit-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    fs::canonicalize(dir).unwrap()
}

fn ok(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{cmd:?} failed:\n{text}");
    o
}

fn biofilm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_biofilm"))
}

fn bash_syntax_ok(script: &Path) {
    ok(Command::new("bash").arg("-n").arg(script));
}

#[test]
fn a_run_emitted_for_mpi_ranks_asks_for_them_and_one_task_runs_as_plain_bash() {
    let dir = scratch("run");
    let config = dir.join("small.toml");
    fs::write(&config, CONFIG).unwrap();
    let ranks = dir.join("ranks");
    let emit = ["--emit-slurm", "--tasks", "4", "--ranks-grid"];
    let o = biofilm().arg("run").arg(&config).arg("--out").arg(&ranks).args(emit).arg("1x1x2").output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("allowed: a grid of --tasks 4 ranks"), "{o:?}");
    ok(biofilm().arg("run").arg(&config).arg("--out").arg(&ranks).args([
        "--emit-slurm",
        "--tasks",
        "4",
        "--ranks-grid",
        "1x2x2",
    ]));
    let script = fs::read_to_string(ranks.join("run.slurm")).unwrap();
    for want in [
        "#SBATCH --ntasks=4",
        "#SBATCH --cpus-per-task=1",
        "srun --mpi=pmix -n 4 ",
        "run --resume",
        "/config.toml --out",
    ] {
        assert!(script.contains(want), "no {want:?} in\n{script}");
    }
    bash_syntax_ok(&ranks.join("run.slurm"));
    assert!(ranks.join("config.toml").exists());

    // One task: no srun, so the script runs here as it would in a job, then finds the run done.
    let one = dir.join("one");
    ok(biofilm().arg("run").arg(&config).arg("--out").arg(&one).arg("--emit-slurm"));
    let o = ok(Command::new("bash").arg(one.join("run.slurm")));
    assert!(one.join("summary.json").exists(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = ok(Command::new("bash").arg(one.join("run.slurm")));
    assert!(String::from_utf8_lossy(&again.stdout).contains("the run has finished"));

    // A directory holding another configuration's run is refused.
    let other = CONFIG.replace("chains = 2", "chains = 3");
    fs::write(&config, other).unwrap();
    let o = biofilm().arg("run").arg(&config).arg("--out").arg(&one).arg("--emit-slurm").output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("another configuration"));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sweep_emitted_for_mpi_ranks_starts_each_replica_on_its_ranks() {
    let dir = scratch("sweep");
    let spec = dir.join("spec.toml");
    fs::write(&spec, SPEC).unwrap();
    let out = dir.join("sweep");
    ok(biofilm().arg("sweep").arg(&spec).arg("--out").arg(&out).args(["--emit-slurm", "--tasks-per-point", "3"]));
    let script = fs::read_to_string(out.join("sweep.slurm")).unwrap();
    for want in [
        "#SBATCH --array=0-1",
        "#SBATCH --ntasks=6",
        "srun --mpi=pmix --exact -n 3 -c 1 ",
        "--replica \"$replica\"",
        "$(seq 0 1)",
    ] {
        assert!(script.contains(want), "no {want:?} in\n{script}");
    }
    bash_syntax_ok(&out.join("sweep.slurm"));

    // What each srun starts, here in one process: only that replica runs.
    let o = ok(biofilm().arg("sweep").arg(&spec).arg("--out").arg(&out).args([
        "--point",
        "1",
        "--replica",
        "1",
        "--quiet",
    ]));
    assert!(String::from_utf8_lossy(&o.stdout).contains("point 1 replica 1 done"));
    let runs: Vec<String> = fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("summary.json").exists())
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(runs, ["p0001-r01"]);
    // A replica the sweep does not have, and a directory holding no sweep, are refused.
    let o = biofilm()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&out)
        .args(["--point", "0", "--replica", "2"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("--replica 2: allowed: 0 to 1"), "{o:?}");
    let o = biofilm()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(dir.join("none"))
        .args(["--point", "0", "--replica", "0"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds no sweep"), "{o:?}");
    fs::remove_dir_all(&dir).unwrap();
}
