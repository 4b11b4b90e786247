//! What only the simulated backend publishes and serves: the ball's truth, the sim clock,
//! ball events and launches.

use iceoryx2::prelude::ZeroCopySend;

/// sim → tracker feed and scoring: the ball's true state, every control period.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::BallTruth")]
#[repr(C)]
pub struct BallTruth {
    pub sequence: u64,
    pub timestamp_ns: u64,
    /// The launch this ball belongs to (0: no ball).
    pub launch_id: u64,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
}

/// The kind of a sim event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    Launch = 1,
    Crossing = 2,
    Contact = 3,
    Landing = 4,
    /// The ball touched the net (the first touch of each launch).
    Net = 5,
    /// A struck ball's first landing was inside the opponent's half (follows its Landing).
    In = 6,
    /// A struck ball's first landing was anywhere else (follows its Landing).
    Out = 7,
}

impl EventKind {
    pub const ALL: [Self; 7] = [
        Self::Launch,
        Self::Crossing,
        Self::Contact,
        Self::Landing,
        Self::Net,
        Self::In,
        Self::Out,
    ];

    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == value)
    }
}

/// sim → anyone: what happened to a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::SimEvent")]
#[repr(C)]
pub struct SimEvent {
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub launch_id: u64,
    /// An [`EventKind`] as u32.
    pub kind: u32,
    pub position: [f64; 3],
    /// Launch: the launch velocity; contact: the velocity leaving the racket.
    pub velocity: [f64; 3],
}

impl SimEvent {
    pub fn kind(&self) -> Option<EventKind> {
        EventKind::from_u32(self.kind)
    }
}

/// operator / learner → sim: throw a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::LaunchRequest")]
#[repr(C)]
pub struct LaunchRequest {
    /// Launch speed, m/s; 0 for the launcher's random flight time.
    pub speed: f64,
    /// Aim point (y, z) on the hitting plane, used when `has_target` is 1.
    pub target: [f64; 2],
    pub has_target: u32,
    /// Draw the throw from this seed when `has_seed` is 1 (else the sim's own stream).
    pub has_seed: u32,
    pub seed: u64,
}

impl LaunchRequest {
    /// The request names a seed for the throw.
    pub fn seeded(&self) -> Option<u64> {
        (self.has_seed == 1).then_some(self.seed)
    }

    /// The request names where the ball must cross.
    pub fn aimed(&self) -> Option<[f64; 2]> {
        (self.has_target == 1).then_some(self.target)
    }
}

/// sim → requester.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::LaunchResponse")]
#[repr(C)]
pub struct LaunchResponse {
    /// 0 when refused.
    pub launch_id: u64,
    pub timestamp_ns: u64,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    /// The ball's drag k, 1/m, and radius, m.
    pub drag: f64,
    pub radius: f64,
    /// The hitting plane x = plane_x the launcher aims through, m.
    pub plane_x: f64,
}

/// sim → everyone in lockstep: the time to follow.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::SimClock")]
#[repr(C)]
pub struct SimClock {
    pub sequence: u64,
    pub timestamp_ns: u64,
}
