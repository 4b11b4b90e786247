//! What rally's tests and benchmarks share, so none writes it again:
//!
//! - [`Domain`]: a test's own iceoryx2 domain and the real processes it starts in it
//!   (rally's binaries, found beside the running test), stopped however the test ends,
//!   the domain's shared memory removed after them;
//! - [`within`] and [`next`]: waiting on the wall clock for something to arrive;
//! - [`CountingAllocator`]: allocations and frees counted on the threads that ask;
//! - [`fixtures`]: the WAM, its ProMP and the zero policy, read from config/;
//! - [`corpus`]: the malformed files the bad-input tests refuse;
//! - [`lab_ca`], [`BridgeKeys`], [`Domain::bridge`]: bridges between a test's domains, with
//!   a lab's certificates;
//! - [`python::venv`]: a PyPI package a test needs, in a venv of its own under target/.

mod alloc;
pub mod corpus;
mod domain;
pub mod fixtures;
mod lab;
pub mod python;
mod wait;

pub use alloc::{Allocations, CountingAllocator};
pub use domain::{Domain, Process, Stack, binary, launch, run, success, workspace_root};
pub use lab::{BridgeKeys, BridgedStack, free_port, lab_ca, thrower};
pub use wait::{next, within};
