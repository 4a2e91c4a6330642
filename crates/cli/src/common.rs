//! The flags shared by the subcommands that run simulations.

use clap::Args;

/// The flags of every subcommand that runs simulations (`run`, `sweep`, `rheo`,
/// `check-kinetics`), flattened into each with one name, default and meaning.
#[derive(Args, Clone, Copy, Debug)]
pub struct SimulationFlags {
    /// Hide the progress bar (and a sweep's line per finished run where standard error is no
    /// terminal).
    #[arg(long)]
    pub quiet: bool,
    /// Build and run even if the estimated memory (of the runs side by side, in a sweep)
    /// exceeds what this machine has available.
    #[arg(long)]
    pub no_memory_check: bool,
}
