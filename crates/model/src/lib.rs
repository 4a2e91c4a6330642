//! `biofilm-model`: the biofilm of `MODEL.md` on the DPD engine.
//!
//! [`config`] holds every parameter, [`builder`] makes the system, [`kinetics`] is the crosslink
//! kinetic Monte Carlo, [`files`] writes and reads every output file, [`analyze`] analyses run and
//! sweep directories, [`render`] turns trajectory frames into pictures.

#![warn(missing_docs)]

pub mod analyze;
pub mod biofilm;
pub mod builder;
pub mod config;
pub mod dynamics;
pub mod fault;
pub mod files;
pub mod kinetics;
pub mod kinetics_check;
pub mod memory;
pub mod operations;
pub mod render;
pub mod rheo;
pub mod rng_streams;
pub mod run_loop;
pub mod runner;
pub mod snapshot;
pub mod sweep;
