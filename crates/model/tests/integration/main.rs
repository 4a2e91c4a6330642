//! The model's integration tests, one binary for all (one link, and one pool of test threads
//! that the long statistical checks share with the short ones). Each module is one subject;
//! `cargo test --release -p biofilm-model --test integration <module>::` runs one.

mod common;
mod decomposed_kinetics;
mod detailed_balance;
mod dt_bonds;
mod extend;
mod fuzz_corpus;
mod resume;
mod rheo_resume;
mod run;
mod run_on_ranks;
mod soak;
mod sweep;
