//! Analysis of biofilm runs and sweeps: statistics of correlated time series, the two-channel
//! fit and the paper's claims, crosslink lifetimes, network connectivity, plots and pictures of
//! frames ([`render`]). Plain data in, plain data out: this crate reads no simulator files (the
//! model's `files` modules do that) and knows nothing of the engine; it reads plain CSV tables
//! by column name ([`table`]).
#![warn(missing_docs)]

pub mod claims;
pub mod compare;
pub mod fit;
pub mod fit_input;
pub mod font;
pub mod lifetimes;
pub mod network;
pub mod plot;
pub mod render;
pub mod report;
pub mod rheology;
pub mod stats;
pub mod table;
