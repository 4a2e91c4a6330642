//! `biofilm check-kinetics`: the τ_G / E_a sensitivity study of [`biofilm_model::kinetics_check`].

use crate::common::SimulationFlags;
use anyhow::Result;
use biofilm_model::files::sweep_tables::Points;
use biofilm_model::files::write_atomic;
use biofilm_model::files::{variant_from_name, variant_name};
use biofilm_model::kinetics_check;
use biofilm_model::sweep::{RunOptions, Sweep};
use clap::Args;
use std::path::{Path, PathBuf};

/// Arguments of `biofilm check-kinetics`.
#[derive(Args, Debug)]
pub struct CheckKineticsArgs {
    /// Sweep directory (rerunning continues it with its own sweep.toml; finished runs are kept).
    #[arg(long, default_value = "biofilm-check-kinetics")]
    out: PathBuf,
    /// Replicas per point (default: the sweep's 4).
    #[arg(long)]
    replicas: Option<usize>,
    /// Only the runs of this scheme (`paper` or `ssa`); the report then covers it alone.
    #[arg(long)]
    scheme: Option<String>,
    /// Runs at once (default: the number of cores).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Print the sweep file and exit.
    #[arg(long)]
    print: bool,
    #[command(flatten)]
    flags: SimulationFlags,
}

/// Runs the check's sweep, then writes and prints the verdicts.
pub fn run(args: &CheckKineticsArgs) -> Result<()> {
    if args.print {
        print!("{}", kinetics_check::SPEC);
        return Ok(());
    }
    // An existing check directory is continued with its own sweep (an older built-in one too).
    let own = args.out.join("sweep.toml");
    let mut s =
        if own.exists() { Sweep::from_file(&own)? } else { Sweep::from_toml(kinetics_check::SPEC, Path::new("."))? };
    if let Some(n) = args.replicas {
        anyhow::ensure!(n >= 1, "--replicas {n}: allowed: at least 1");
        s.replicas = n;
    }
    let subset = match &args.scheme {
        None => None,
        Some(name) => {
            let scheme =
                variant_from_name(name).ok_or_else(|| anyhow::anyhow!("--scheme {name}: allowed: paper, ssa"))?;
            let mut points = Vec::new();
            for p in 0..s.n_points() {
                if s.point_config(p)?.crosslinks.scheme == scheme {
                    points.push(p);
                }
            }
            Some(points)
        }
    };
    let opts =
        RunOptions { jobs: args.jobs, subset, skip_memory_check: args.flags.no_memory_check, ..RunOptions::default() };
    crate::sweep::run_with_bar(&s, &args.out, &opts, args.flags.quiet)?;
    let points = Points::read(&args.out.join("points.csv"))?;
    let report = kinetics_check::analyse(&points.rows)?;
    write_atomic(&args.out.join("kinetics-check.json"), &serde_json::to_string_pretty(&report)?)?;
    let md = kinetics_check::markdown(&report);
    write_atomic(&args.out.join("kinetics-check.md"), &md)?;
    for v in &report.verdicts {
        println!(
            "{:>5} {:>4} vs {:<5}: {} (min p = {:.3}, max |Δ|/σ = {:.1}, min trend p = {:.3}; agree up to {}){}",
            variant_name(v.scheme),
            v.quantity,
            v.varied,
            if v.independent { "independent" } else { "DEPENDS" },
            v.min_p,
            v.max_pair_sigma,
            v.min_trend_p,
            v.agree_up_to.map_or("none".into(), |a| a.to_string()),
            if v.all_steady { "" } else { "; not every run reached its steady state" }
        );
    }
    println!("full tables: {}", args.out.join("kinetics-check.md").display());
    Ok(())
}
