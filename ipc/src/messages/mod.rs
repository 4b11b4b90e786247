//! Every payload of rally's services. Each is `#[repr(C)]`, fixed-size and `Copy`, so
//! iceoryx2 moves it through shared memory without serialising, and each declares a
//! stable type name (`rally::v1::…`) that a backend in another language declares too:
//! iceoryx2 connects two ports only when name, size and alignment agree. A layout change
//! bumps the version in the name, so an old peer is refused instead of misread.
//!
//! Every message carries a sequence number (strictly increasing per publisher) and a
//! timestamp in ns (the sim clock in lockstep; the backend's CLOCK_MONOTONIC since it
//! started in real time). An f64 that was not measured is NaN (JSON: null), never 0.

mod arm;
mod bridge;
mod daemon;
mod nan;
mod policy;
mod reason;
mod sim;
mod tracker;

pub use arm::{CommandMode, CommandRejection, JointCommand, JointState, status};
pub use bridge::{BRIDGE_PEERS, BridgeStatus};
pub use daemon::{
    DROP_REASONS, DropReason, EpisodeReason, EpisodeReport, Phase, ReturnFate, TargetAnswer,
    TargetRequest, Telemetry, faults,
};
pub use policy::{PolicyAnswer, PolicyMessage, PolicyMessageError};
pub use reason::REASON_BYTES;
pub use sim::{BallTruth, EventKind, LaunchRequest, LaunchResponse, SimClock, SimEvent};
pub use tracker::BallObservation;

/// The arm's joint count.
pub const DOF: usize = rally_core::robot::DOF;

/// A message a program sends or receives beyond the iceoryx2 port itself: a payload that
/// serde encodes as well (what crosses a bridge, and what a live command may ask a
/// remote stack).
pub trait Message:
    core::fmt::Debug
    + Copy
    + iceoryx2::prelude::ZeroCopySend
    + serde::Serialize
    + serde::de::DeserializeOwned
    + 'static
{
}

impl<T> Message for T where
    T: core::fmt::Debug
        + Copy
        + iceoryx2::prelude::ZeroCopySend
        + serde::Serialize
        + serde::de::DeserializeOwned
        + 'static
{
}
