//! rallyd: the fixed-rate control daemon (docs/daemon.md).

pub mod clock;
pub mod config;
pub mod controller;
pub mod record;
pub mod requests;
pub mod safety;
