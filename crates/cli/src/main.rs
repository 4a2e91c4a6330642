//! `biofilm`: the command line of the biofilm simulator.

mod bench;

use clap::{Parser, Subcommand};

/// Mesoscale DPD simulator of bacterial biofilms with reversible crosslinks.
#[derive(Parser)]
#[command(name = "biofilm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time a reference workload (the same physics as ../shared/bench/lammps) and print JSON.
    Bench(bench::BenchArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Bench(args) => bench::run(&args),
    }
}
