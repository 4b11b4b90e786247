//! What only the simulated backend publishes and serves: the ball's truth, the sim clock,
//! ball events and launches.

use iceoryx2::prelude::ZeroCopySend;
use rally_core::ball::{SpinDraw, SpinKind};

/// sim → tracker feed and scoring: the ball's true state, every control period.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::BallTruth")]
#[repr(C)]
pub struct BallTruth {
    /// Strictly increasing, one per sample.
    pub sequence: u64,
    /// The sim's time, on the backend's clock, ns.
    pub timestamp_ns: u64,
    /// The launch this ball belongs to (0: no ball).
    pub launch_id: u64,
    /// The ball's centre, world frame, m.
    pub position: [f64; 3],
    /// Its velocity, m/s.
    pub velocity: [f64; 3],
}

/// The kind of a sim event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    /// The launcher threw a ball.
    Launch = 1,
    /// The ball crossed the hitting plane.
    Crossing = 2,
    /// The racket met the ball.
    Contact = 3,
    /// The ball first touched the floor.
    Landing = 4,
    /// The ball touched the net (the first touch of each launch).
    Net = 5,
    /// A struck ball's first landing was inside the opponent's half (follows its Landing).
    In = 6,
    /// A struck ball's first landing was anywhere else (follows its Landing).
    Out = 7,
}

impl EventKind {
    /// Every kind, in the order of their values.
    pub const ALL: [Self; 7] = [
        Self::Launch,
        Self::Crossing,
        Self::Contact,
        Self::Landing,
        Self::Net,
        Self::In,
        Self::Out,
    ];

    /// The kind of wire value `value`, if it is one.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == value)
    }
}

/// sim → anyone: what happened to a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::SimEvent")]
#[repr(C)]
pub struct SimEvent {
    /// Strictly increasing, one per event.
    pub sequence: u64,
    /// When it happened, on the backend's clock, ns.
    pub timestamp_ns: u64,
    /// The launch the ball belongs to.
    pub launch_id: u64,
    /// An [`EventKind`] as u32.
    pub kind: u32,
    /// Where it happened, world frame, m.
    pub position: [f64; 3],
    /// Launch: the launch velocity; contact: the velocity leaving the racket.
    pub velocity: [f64; 3],
}

impl SimEvent {
    /// The event's kind, if `kind` is one ([`EventKind`]).
    pub fn kind(&self) -> Option<EventKind> {
        EventKind::from_u32(self.kind)
    }
}

/// operator / learner → sim: throw a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v2::LaunchRequest")]
#[repr(C)]
pub struct LaunchRequest {
    /// Launch speed, m/s; 0 for the launcher's random flight time.
    pub speed: f64,
    /// Aim point (y, z) on the hitting plane, used when `has_target` is 1.
    pub target: [f64; 2],
    /// 1 when `target` is to be used.
    pub has_target: u32,
    /// Draw the throw from this seed when `has_seed` is 1 (else the sim's own stream).
    pub has_seed: u32,
    /// The throw's random seed (used when `has_seed` is 1).
    pub seed: u64,
    /// How to spin the ball: 0 as the launcher's `[launcher]` says, else a
    /// [`SpinKind`]'s code ([`LaunchRequest::SPIN_KINDS`]) with the rate drawn from
    /// `spin_rad_s`.
    pub spin_kind: u32,
    /// The spin's rate range [lo, hi], rad/s (with a `spin_kind`).
    pub spin_rad_s: [f64; 2],
}

impl LaunchRequest {
    /// The spin kinds' codes on the wire: 1 + the index here.
    pub const SPIN_KINDS: [SpinKind; 5] = [
        SpinKind::None,
        SpinKind::Topspin,
        SpinKind::Backspin,
        SpinKind::Sidespin,
        SpinKind::Random,
    ];

    /// A request of the launcher's own ball: no target, speed, seed or spin.
    pub const LAUNCHERS: Self = Self {
        speed: 0.0,
        target: [0.0; 2],
        has_target: 0,
        has_seed: 0,
        seed: 0,
        spin_kind: 0,
        spin_rad_s: [0.0; 2],
    };

    /// The request names a seed for the throw.
    pub fn seeded(&self) -> Option<u64> {
        (self.has_seed == 1).then_some(self.seed)
    }

    /// The request names where the ball must cross.
    pub fn aimed(&self) -> Option<[f64; 2]> {
        (self.has_target == 1).then_some(self.target)
    }

    /// The spin the request asks for; None for the launcher's own, and for a code or a
    /// rate range that is not one (finite, 0 ≤ lo ≤ hi).
    pub fn spin(&self) -> Option<SpinDraw> {
        let kind = *Self::SPIN_KINDS.get(self.spin_kind.checked_sub(1)? as usize)?;
        let [lo, hi] = self.spin_rad_s;
        (lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi).then_some(SpinDraw {
            kind,
            rate: [lo, hi],
        })
    }

    /// This request spinning its ball as `draw` says.
    pub fn spinning(self, draw: SpinDraw) -> Self {
        let code = Self::SPIN_KINDS
            .iter()
            .position(|k| *k == draw.kind)
            .map_or(0, |i| i as u32 + 1);
        Self {
            spin_kind: code,
            spin_rad_s: draw.rate,
            ..self
        }
    }
}

/// sim → requester.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v2::LaunchResponse")]
#[repr(C)]
pub struct LaunchResponse {
    /// 0 when refused.
    pub launch_id: u64,
    /// When the ball left the launcher, on the backend's clock, ns.
    pub timestamp_ns: u64,
    /// Where it left, world frame, m.
    pub position: [f64; 3],
    /// Its launch velocity, m/s.
    pub velocity: [f64; 3],
    /// The ball's drag k, 1/m, and radius, m.
    pub drag: f64,
    /// The ball's radius, m.
    pub radius: f64,
    /// The hitting plane x = plane_x the launcher aims through, m.
    pub plane_x: f64,
    /// The ball's spin at launch, rad/s (world frame).
    pub spin: [f64; 3],
}

/// sim → everyone in lockstep: the time to follow.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("rally::v1::SimClock")]
#[repr(C)]
pub struct SimClock {
    /// Strictly increasing, one per step.
    pub sequence: u64,
    /// The sim's time, on the backend's clock, ns.
    pub timestamp_ns: u64,
}
