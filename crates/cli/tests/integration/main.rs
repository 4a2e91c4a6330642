//! The command line's integration tests, one binary for all (one link, and one pool of test
//! threads). Each module is one subject; `cargo test --release -p biofilm-cli --test
//! integration <module>::` runs one.

mod analyze;
mod analyze_sweep;
mod common;
mod faults;
mod fit;
mod guide_links;
mod guide_reference;
mod layering;
mod render;
mod run_output;
mod self_contained;
mod slurm;
mod slurm_emit;
mod user_errors;
