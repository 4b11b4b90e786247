//! rally's whole-stack tests: real processes of several programs in an iceoryx2 domain of
//! their own per test. One module per concern; `cargo test --workspace --release` builds
//! every program they start.

mod bad_input;
mod bridge_doors;
mod demo;
mod examples;
mod faults;
mod hostile;
mod launch;
mod lockstep;
mod many_stacks;
mod natnet;
mod online;
mod policy;
mod record;
mod target;
mod view;
