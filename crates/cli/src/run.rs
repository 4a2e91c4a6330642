//! `biofilm run` and `biofilm config`: the thin command-line layer over
//! [`biofilm_model::runner`].

use crate::common::SimulationFlags;
use anyhow::{Context, Result, bail};
use biofilm_engine::domain::{Comm, RankGrid};
use biofilm_model::config::{Config, ConfigError};
use biofilm_model::dynamics::Decomposition;
use biofilm_model::runner;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Arguments of `biofilm config`.
#[derive(Args, Debug)]
pub struct ConfigArgs {
    /// Preset to print (`default`, `paper` or `study`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// With `--preset paper`: the paper's composition (bacteria's volume fraction, shell beads
    /// per polymer bead, chains of 100) in a box near this edge (rc).
    #[arg(long = "box", value_name = "L")]
    box_length: Option<f64>,
    /// Print the keys as the user guide's Markdown reference page (a table per section: key,
    /// type, default, meaning) instead of TOML.
    #[arg(long, conflicts_with = "box_length")]
    markdown: bool,
}

/// The preset `name`, scaled to the paper's composition near `box_length` if given, and the
/// comment that says how.
fn preset(name: &str, box_length: Option<f64>) -> Result<(Config, String)> {
    match box_length {
        None => Ok((Config::preset(name)?, String::new())),
        Some(l) if name == "paper" => {
            let (c, composition) = Config::paper_at_box(l)?;
            Ok((c, composition.comment()))
        }
        Some(_) => bail!("--box scales the paper's composition: use it with --preset paper, not --preset {name}"),
    }
}

/// Arguments of `biofilm run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// TOML configuration (missing keys take the defaults); without it the preset runs.
    config: Option<PathBuf>,
    /// Preset used when no CONFIG is given (`default`, `paper` or `study`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// With `--preset paper`: the paper's composition in a box near this edge (see `biofilm
    /// config --box`).
    #[arg(long = "box", value_name = "L", conflicts_with = "config")]
    box_length: Option<f64>,
    /// Output directory.
    #[arg(long, default_value = "biofilm-run")]
    out: PathBuf,
    /// Continue the run in this directory from its last checkpoint (uses its config.toml).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "out", "box_length"])]
    resume: Option<PathBuf>,
    /// With --resume: run to this production (τ0) instead of the run's own, at least as far as
    /// it has come; a finished run goes on from its last step (the directory's config.toml is
    /// rewritten with it).
    #[arg(long, value_name = "T", requires = "resume")]
    production: Option<f64>,
    /// Stop after this many steps in total, as if killed (for testing resume).
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
    /// Print the summary as JSON (what summary.json holds) instead of a few lines for a person.
    /// Those lines are printed only where standard output is a terminal: piped or redirected,
    /// a run prints the JSON without this flag.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    flags: SimulationFlags,
    /// Under `mpirun` (a build with `--features mpi`): the rank grid PXxPYxPZ (default: the
    /// grid with the fewest ghosts).
    #[arg(long, value_name = "PXxPYxPZ")]
    ranks_grid: Option<String>,
    /// Write OUT/config.toml and OUT/run.slurm, a SLURM job that runs (and, submitted again,
    /// continues) this run on --tasks MPI ranks of run.threads threads, and exit.
    #[arg(long, conflicts_with_all = ["resume", "stop_after"])]
    emit_slurm: bool,
    /// With --emit-slurm: MPI ranks (SLURM tasks) for the run.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "emit_slurm")]
    tasks: usize,
}

/// Prints the documented configuration.
pub fn config(args: &ConfigArgs) -> Result<()> {
    let (config, comment) = preset(&args.preset, args.box_length)?;
    if args.markdown {
        print!("{}", config.documented_markdown());
    } else {
        print!("{comment}{}", config.documented_toml());
    }
    Ok(())
}

/// Reads the configuration at `path` with `parse`: `Config::from_toml` for a user's file,
/// `Config::from_stored_toml` for one this tool wrote into a run directory.
fn read_config(path: &PathBuf, parse: fn(&str) -> Result<Config, ConfigError>) -> Result<Config> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&text).with_context(|| format!("in {}", path.display()))
}

/// Runs the model and writes the output directory: in this process, or cut over the MPI ranks
/// it was launched on (`comm`, of more than one rank), where rank 0 prints and writes.
pub fn run(args: &RunArgs, comm: Option<&dyn Comm>) -> Result<()> {
    let comm = comm.filter(|c| c.size() > 1);
    let grid = args.ranks_grid.as_deref().map(RankGrid::parse).transpose()?;
    if grid.is_some() && comm.is_none() && !args.emit_slurm {
        bail!("--ranks-grid cuts a run over MPI ranks: start it with `mpirun -np N` (a build with --features mpi)");
    }
    let decomposition = match comm {
        None => Decomposition::Whole,
        Some(comm) => Decomposition::Ranks { comm, grid },
    };
    let root = comm.is_none_or(|c| c.rank() == 0);
    let (config, out, resume) = match &args.resume {
        Some(dir) => {
            if !dir.join("checkpoint.json").exists() {
                bail!("{} has no checkpoint.json to resume from", dir.display());
            }
            let config = read_config(&dir.join("config.toml"), Config::from_stored_toml)?;
            let config = match args.production {
                // Rank 0 (or the one process) checks and rewrites the directory (an error there
                // ends every rank); the others take the same lengthened configuration.
                Some(t) if root => runner::extend(&config, dir, t)?,
                Some(t) => Config { run: biofilm_model::config::Run { production: t, ..config.run }, ..config },
                None => config,
            };
            (config, dir.clone(), true)
        }
        None => {
            let config = match &args.config {
                Some(path) => read_config(path, Config::from_toml)?,
                None => preset(&args.preset, args.box_length)?.0,
            };
            (config, args.out.clone(), false)
        }
    };
    if args.emit_slurm {
        if args.tasks == 0 {
            bail!("--tasks 0: allowed: 1 (one process) or more (MPI ranks)");
        }
        fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let out = fs::canonicalize(&out)?;
        let exe = std::env::current_exe().context("locating the biofilm binary")?;
        if let Some(g) = &grid
            && g.ranks() != args.tasks
        {
            bail!(
                "--ranks-grid {:?} needs {} ranks: allowed: a grid of --tasks {} ranks",
                g.dims,
                g.ranks(),
                args.tasks
            );
        }
        let grid = args.ranks_grid.as_deref();
        let script = runner::prepare_slurm_run(&config, &out, &exe.display().to_string(), args.tasks, grid)?;
        println!("wrote {}; submit it with sbatch", script.display());
        return Ok(());
    }
    if !args.flags.no_memory_check {
        // On ranks, each one on this node builds and settles the whole system before it takes
        // its domain.
        let here = if comm.is_some() { ranks_on_this_node() } else { 1 };
        biofilm_model::memory::check(&config, here).with_context(|| match here {
            1 => String::from("checking the memory"),
            n => format!("{n} MPI ranks on this node, each building the whole system before it takes its domain"),
        })?;
    }
    let bar = if args.flags.quiet || !root { ProgressBar::hidden() } else { ProgressBar::new(0) };
    let steps = ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} steps (eta {eta}) {msg}")?;
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} solvent beads placed")?);
    let mut progress = |report: runner::Report| match report {
        runner::Report::Building(placed, all) => {
            bar.set_length(all as u64);
            bar.set_position(placed as u64);
        }
        runner::Report::Built(_) if !root => {}
        runner::Report::Built(r) => {
            bar.set_style(steps.clone());
            bar.suspend(|| eprintln!(
                "built {} beads: {} solvent, {} polymer, {} shell ({} sticky); bacteria fill {:.1} % of the box, density outside {:.3}",
            r.n_beads,
            r.n_solvent,
            r.n_polymer,
            r.n_shell,
            r.n_sticky,
            100.0 * r.bacteria_volume_fraction,
            r.density_outside
            ))
        }
        runner::Report::Ranks(n, [px, py, pz], ghosts) if root => {
            bar.suspend(|| eprintln!("cut over {n} MPI ranks on a {px}x{py}x{pz} grid ({ghosts} ghosts on rank 0)"))
        }
        runner::Report::Ranks(..) => {}
        runner::Report::Step(k, total, o) => {
            bar.set_length(total);
            bar.set_position(k);
            if let Some(o) = o {
                bar.set_message(format!("N_pp {} N_pb {} T {:.3}", o.n_pp, o.n_pb, o.temperature));
            }
        }
    };
    let summary = runner::run_on(decomposition, &config, &out, resume, args.stop_after, &mut progress)?;
    bar.finish();
    if let Some(s) = summary {
        if args.json || !std::io::stdout().is_terminal() {
            println!("{}", serde_json::to_string_pretty(&s)?);
        } else {
            print!("{}", human_summary(&s, &out));
        }
    }
    Ok(())
}

/// MPI ranks on this node, from the launcher's environment (Open MPI, MPICH, Slurm's largest
/// tasks per node); 1 when it says nothing.
fn ranks_on_this_node() -> usize {
    let var = |v: &str| std::env::var(v).ok();
    let slurm = || {
        // "4", "4(x2)", "4(x2),3": the counts per node, the largest first or not.
        var("SLURM_STEP_TASKS_PER_NODE")?
            .split(',')
            .filter_map(|part| part.split('(').next()?.trim().parse::<usize>().ok())
            .max()
    };
    ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"]
        .iter()
        .find_map(|v| var(v)?.trim().parse().ok())
        .or_else(slurm)
        .unwrap_or(1)
        .max(1)
}

/// The few lines `biofilm run` ends with on a terminal: the plateau N_pp, N_pb, x and y with
/// their standard errors, whether the steady state was reached (and over which window), the
/// wall time and speed, and where the files are and what to run next.
pub fn human_summary(s: &runner::Summary, out: &Path) -> String {
    let st = &s.steady;
    let dir = shell_word(&out.display().to_string());
    let mut text = format!(
        "plateau (mean ± standard error): N_pp = {}, N_pb = {}, x = {}, y = {}\n",
        with_error(&st.n_pp),
        with_error(&st.n_pb),
        with_error(&st.x),
        with_error(&st.y)
    );
    if st.reached {
        text += &format!("steady: reached, averaged over {}\n", st.window);
    } else {
        text += &format!(
            "not steady: the plateau values are those of {}\n  why: {}\n  run it longer: biofilm run --resume {dir} --production T (τ0, beyond this run's)\n",
            st.window, st.test
        );
    }
    text += &format!(
        "{} steps of {} beads in {}: {}, {}\n",
        s.steps,
        s.build.n_beads,
        wall_time(s.wall_s),
        si(s.steps as f64 / s.wall_s, "steps/s"),
        si(s.atom_steps_per_s, "atom-steps/s")
    );
    text += &format!(
        "files in {}: summary.json (this, as JSON: --json), timeseries.csv, events.csv, trajectory.gsd\n",
        out.display()
    );
    text += &format!("plots and report: biofilm analyze {dir}\n");
    text
}

/// `mean ± stderr` to two significant digits of the error (the mean alone, to four digits,
/// where the error is zero or unknown).
fn with_error(p: &runner::Plateau) -> String {
    if !(p.stderr.is_finite() && p.stderr > 0.0) {
        return format!("{:.4} (no error estimate)", p.mean);
    }
    let decimals = (1 - p.stderr.log10().floor() as i32).clamp(0, 8) as usize;
    format!("{:.*} ± {:.*}", decimals, p.mean, decimals, p.stderr)
}

/// A wall time in seconds, minutes or hours, as a person reads it.
fn wall_time(seconds: f64) -> String {
    match seconds {
        s if s < 120.0 => format!("{s:.1} s"),
        s if s < 7200.0 => format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64),
        s => format!("{} h {:02} min", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64),
    }
}

/// `value` `unit` with an SI prefix (k, M, G) and three significant digits.
fn si(value: f64, unit: &str) -> String {
    let (v, prefix) = [(1e9, "G"), (1e6, "M"), (1e3, "k")]
        .into_iter()
        .find(|&(u, _)| value >= u)
        .map_or((value, ""), |(u, p)| (value / u, p));
    let decimals = if v >= 100.0 {
        0
    } else if v >= 10.0 {
        1
    } else {
        2
    };
    let gap = if prefix.is_empty() { "" } else { " " };
    format!("{v:.decimals$} {prefix}{gap}{unit}")
}

/// `word` as one word of a shell command: as it is when it is plainly safe, else in single
/// quotes.
fn shell_word(word: &str) -> String {
    if !word.is_empty() && word.chars().all(|c| c.is_ascii_alphanumeric() || "_-./+:=,@%".contains(c)) {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use biofilm_model::builder::BuildReport;
    use biofilm_model::runner::{ChannelEvents, Plateau, SteadyState, Summary};

    fn plateau(mean: f64, stderr: f64) -> Plateau {
        Plateau { mean, stderr, g: 1.0, n_eff: 20.0 }
    }

    /// A summary as a 40 τ0 run of the default model writes it.
    fn summary(reached: bool) -> Summary {
        Summary {
            version: "0.1.0",
            build: BuildReport {
                n_beads: 12439,
                n_solvent: 9879,
                n_polymer: 800,
                n_shell: 1760,
                n_sticky: 352,
                bacteria_volume_fraction: 0.13,
                density_outside: 3.0,
            },
            steps: 1250,
            wall_s: 10.27,
            kinetics_fraction_of_wall: 0.002,
            atom_steps_per_s: 1.514e6,
            steady: SteadyState {
                from_time: 43.0,
                window: "t ≥ 43.0 τ0: 8 of 40 production samples".into(),
                reached,
                test: "effective samples N_pp 7, N_pb 8 (at least 10: false)".into(),
                n_pp: plateau(183.75, 1.33),
                n_pb: plateau(30.125, 0.89),
                x: plateau(0.85920, 0.00391),
                y: plateau(0.14080, 0.00391),
                rg: plateau(2.98, 0.012),
                anchored_bacteria: plateau(4.0, 0.0),
                temperature: plateau(0.997, 0.003),
                change_n_pp: 47.0,
                change_n_pb: 5.4,
            },
            events_created: 899,
            events_broken: 682,
            events_forced: 4,
            events_pp: ChannelEvents::default(),
            events_pb: ChannelEvents::default(),
            lifetimes: Default::default(),
        }
    }

    /// The lines name the plateau values with their errors, the verdict, the wall time and
    /// speed, the directory with its files, and `biofilm analyze`.
    #[test]
    fn human_summary_says_what_happened_and_where() {
        let out = Path::new("/tmp/my run");
        let text = human_summary(&summary(false), out);
        for want in [
            "N_pp = 183.8 ± 1.3",
            "N_pb = 30.12 ± 0.89",
            "x = 0.8592 ± 0.0039",
            "y = 0.1408 ± 0.0039",
            "not steady",
            "t ≥ 43.0 τ0",
            "effective samples",
            "1250 steps of 12439 beads in 10.3 s",
            "1.51 M atom-steps/s",
            "files in /tmp/my run: summary.json",
            "timeseries.csv",
            "events.csv",
            "trajectory.gsd",
            "biofilm analyze '/tmp/my run'",
            "biofilm run --resume '/tmp/my run' --production T",
        ] {
            assert!(text.contains(want), "no {want:?} in\n{text}");
        }
        let text = human_summary(&summary(true), Path::new("runs/a"));
        assert!(text.contains("steady: reached, averaged over t ≥ 43.0 τ0"), "{text}");
        assert!(!text.contains("not steady") && !text.contains("--resume"), "{text}");
        assert!(text.contains("biofilm analyze runs/a"), "{text}");
        assert!(text.lines().count() <= 6, "a few lines, not {}:\n{text}", text.lines().count());
    }

    /// Errors set the digits; a zero or unknown one leaves the mean to four; wall times read
    /// in seconds, minutes or hours.
    #[test]
    fn numbers_read_as_a_person_writes_them() {
        assert_eq!(with_error(&plateau(0.5, f64::NAN)), "0.5000 (no error estimate)");
        assert_eq!(with_error(&plateau(1234.4, 25.0)), "1234 ± 25");
        assert_eq!(wall_time(75.04), "75.0 s");
        assert_eq!(wall_time(725.0), "12 min 05 s");
        assert_eq!(wall_time(3.0 * 3600.0 + 360.0), "3 h 06 min");
        assert_eq!(si(512.0, "steps/s"), "512 steps/s");
        assert_eq!(si(2.5e9, "atom-steps/s"), "2.50 G atom-steps/s");
    }
}
