//! `biofilm-model`: the biofilm of `MODEL.md` on the DPD engine.
//!
//! [`config`] holds every parameter; [`kinetics`] the crosslink kinetic Monte Carlo.

pub mod config;
pub mod kinetics;
