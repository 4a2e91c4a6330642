//! The engine's integration tests, one binary for all (one link, and one pool of test
//! threads that the long statistical checks share with the short ones). Each module is one
//! subject; `cargo test --release -p biofilm-engine --test integration <module>::` runs one.

mod bonds;
mod common;
mod decomposed;
mod decomposed_integrators;
mod determinism;
mod dpd_fluid;
mod errors;
mod gsd;
mod network;
mod respa;
mod rigid;
mod shardlow;
mod shear;
mod snapshot;
mod viscosity;
