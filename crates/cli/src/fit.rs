//! `biofilm fit`: model fits to tables of measured bond fractions (e.g. a sweep's results.csv).

use anyhow::{Context, Result};
use biofilm_analysis::fit::{FitOptions, TwoChannelFit, fit_two_channel, plot_two_channel};
use biofilm_analysis::fit_input::{FitInput, Point};
use clap::{Args, Subcommand};
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `biofilm fit`.
#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(subcommand)]
    model: Model,
}

#[derive(Subcommand, Debug)]
enum Model {
    /// Two-channel model x(r) = w_pp (r0−r)^α / [w_pp (r0−r)^α + w_pb r^β], w = exp(E_e):
    /// α, β, r0 (and α, β at r0 = 1), errors, goodness of fit, comparison, bootstrap, r*.
    /// Prints JSON.
    TwoChannel(TwoChannelArgs),
}

#[derive(Args, Debug)]
struct TwoChannelArgs {
    /// CSV with columns r, x, x_err, e_pp, e_pb (or a sweep's results.csv; rows sharing `point`
    /// are replicas).
    table: PathBuf,
    /// Bootstrap resamples (0: none).
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fit only the r0 = 1 variant (no free r0, no comparison).
    #[arg(long)]
    r0_fixed: bool,
    /// Also give the crossover r* at E_PP:E_PB (kBT); repeatable.
    #[arg(long = "crossover-at", value_name = "E_PP:E_PB", value_parser = parse_pair)]
    crossover_at: Vec<(f64, f64)>,
    /// Plot data and fitted curves to this .png or .svg.
    #[arg(long)]
    plot: Option<PathBuf>,
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected E_PP:E_PB"))?;
    let num = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    Ok((num(a)?, num(b)?))
}

#[derive(Serialize)]
struct Output<'a> {
    table: String,
    points: &'a [Point],
    fit: &'a TwoChannelFit,
}

/// Runs `biofilm fit`.
pub fn run(args: &FitArgs) -> Result<()> {
    match &args.model {
        Model::TwoChannel(a) => two_channel(a),
    }
}

fn two_channel(a: &TwoChannelArgs) -> Result<()> {
    let table = FitInput::read(&a.table)?;
    table.require_points(if a.r0_fixed { 2 } else { 3 })?;
    let opts = FitOptions {
        bootstrap: a.bootstrap,
        seed: a.seed,
        r0_fixed_only: a.r0_fixed,
        crossover_energies: a.crossover_at.clone(),
    };
    let fit = fit_two_channel(&table.points, &opts).with_context(|| format!("fitting {}", a.table.display()))?;
    if let Some(p) = &a.plot {
        plot_two_channel(p, &table.points, &fit)?;
    }
    let out = Output { table: a.table.display().to_string(), points: &table.points, fit: &fit };
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
