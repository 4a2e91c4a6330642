//! `biofilm analyze`: the thin command-line layer over [`biofilm_model::analyze`].

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `biofilm analyze`.
#[derive(Args, Debug)]
pub struct AnalyzeArgs {
    /// Run directory (written by `biofilm run`) or sweep directory (written by `biofilm sweep`).
    dir: PathBuf,
    /// Where to write the analysis (default DIR/analysis).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `biofilm analyze` and prints the path of the report.
pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let report = biofilm_model::analyze::analyze(&args.dir, args.out.as_deref())?;
    println!("{}", report.display());
    Ok(())
}
