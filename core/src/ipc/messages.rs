//! The messages between rally's processes. Every one is `#[repr(C)]`, fixed-size and
//! `Copy`, so iceoryx2 moves it through shared memory without serialising; they all live
//! here, in one crate, because iceoryx2 matches payload types by their type name.
//! Times are nanoseconds on the sim clock (lockstep) or CLOCK_MONOTONIC since the
//! backend started (real time); every message carries its sequence number. The ones
//! rallyd reads and writes also serialise, for its recordings.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The arm's joint count.
pub const DOF: usize = 7;

/// What a joint command asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandMode {
    /// Track the setpoints (q, q̇, q̈, plus the feed-forward torque if flagged).
    Track = 1,
    /// Hold the current position; the setpoints are ignored.
    Hold = 2,
}

/// rallyd → backend, 500 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct JointCommand {
    /// Strictly increasing; a command that does not increase it is rejected.
    pub sequence: u64,
    /// When rallyd computed it, on the backend's clock (the time of the state it used).
    pub timestamp_ns: u64,
    /// A `CommandMode` as u32; anything else is rejected.
    pub mode: u32,
    /// 1 when `torque` is to be added as feed-forward.
    pub has_torque: u32,
    pub q: [f64; DOF],
    pub qd: [f64; DOF],
    pub qdd: [f64; DOF],
    pub torque: [f64; DOF],
    /// For tracing latency (backends ignore both): the sequence of the newest tracker
    /// observation rallyd had taken in when it computed this command (0: none yet), and
    /// when it published it on CLOCK_MONOTONIC, ns.
    pub observation_sequence: u64,
    pub published_ns: u64,
}

impl JointCommand {
    pub fn track(
        sequence: u64,
        timestamp_ns: u64,
        q: [f64; DOF],
        qd: [f64; DOF],
        qdd: [f64; DOF],
    ) -> Self {
        Self {
            sequence,
            timestamp_ns,
            mode: CommandMode::Track as u32,
            has_torque: 0,
            q,
            qd,
            qdd,
            torque: [0.0; DOF],
            observation_sequence: 0,
            published_ns: 0,
        }
    }

    pub fn mode(&self) -> Option<CommandMode> {
        match self.mode {
            1 => Some(CommandMode::Track),
            2 => Some(CommandMode::Hold),
            _ => None,
        }
    }
}

/// Why the backend rejected the last rejected command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandRejection {
    None = 0,
    NonFinite = 1,
    UnknownMode = 2,
    /// Older than the command timeout, or not newer than the last accepted one.
    Stale = 3,
    OutOfRange = 4,
}

/// Status bits of a joint state.
pub mod status {
    /// Tracking the last command.
    pub const TRACKING: u32 = 1;
    /// Holding position: no command yet, a Hold command, or commands timed out.
    pub const HOLDING: u32 = 1 << 1;
    /// Commands stopped for longer than the timeout (cleared when they return).
    pub const COMMAND_TIMEOUT: u32 = 1 << 2;
    /// The last command was rejected (see `last_rejection`).
    pub const REJECTED: u32 = 1 << 3;
    /// The backend is in a fault it does not recover from by itself.
    pub const FAULT: u32 = 1 << 4;
}

/// backend → rallyd, 500 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct JointState {
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub q: [f64; DOF],
    pub qd: [f64; DOF],
    /// The torque the joint controller applied, N·m.
    pub torque: [f64; DOF],
    /// `status` bits.
    pub status: u32,
    /// A `CommandRejection` as u32.
    pub last_rejection: u32,
    pub rejected_commands: u64,
    /// The sequence of the command being tracked (0 before the first).
    pub command_sequence: u64,
}

impl JointState {
    /// An arm tracking its command at (q, q̇), no torque reported, nothing rejected: what
    /// a mirroring backend (benchmarks, tests) publishes.
    pub fn tracking(
        sequence: u64,
        timestamp_ns: u64,
        q: [f64; DOF],
        qd: [f64; DOF],
        command_sequence: u64,
    ) -> Self {
        Self {
            sequence,
            timestamp_ns,
            q,
            qd,
            torque: [0.0; DOF],
            status: status::TRACKING,
            last_rejection: 0,
            rejected_commands: 0,
            command_sequence,
        }
    }
}

/// sim → tracker feed and scoring: the ball's true state, every control period.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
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
}

/// sim → anyone: what happened to a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct SimEvent {
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub launch_id: u64,
    /// An `EventKind` as u32.
    pub kind: u32,
    pub position: [f64; 3],
    /// Launch: the launch velocity; contact: the velocity leaving the racket.
    pub velocity: [f64; 3],
}

/// operator / learner → sim: throw a ball.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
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

/// sim → requester.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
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

/// operator / learner → rallyd: return the balls to τ_des = (x, y) on the floor, world,
/// m, from the next commit on (`rally/daemon/target`, request-response).
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TargetRequest {
    pub target: [f64; 2],
}

/// rallyd → requester.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TargetAnswer {
    /// 0 when refused: a target that is not finite or further than
    /// [`crate::hitting::MAX_TARGET`] from the arm's base.
    pub accepted: u32,
    /// The target of the next commit: the new one, or the old one when refused.
    pub target: [f64; 2],
}

/// tracker feed → rallyd: one ball observation, 120 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct BallObservation {
    pub sequence: u64,
    /// When the camera saw it (not when it was published).
    pub timestamp_ns: u64,
    pub position: [f64; 3],
}

/// sim → everyone in lockstep: the time to follow.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct SimClock {
    pub sequence: u64,
    pub timestamp_ns: u64,
}

/// Seconds to the nanoseconds messages carry.
pub fn to_ns(seconds: f64) -> u64 {
    (seconds * 1e9).round().max(0.0) as u64
}

/// Nanoseconds to seconds.
pub fn to_seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// rallyd's episode phase, as in telemetry and reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Phase {
    Idle = 0,
    Tracking = 1,
    Committed = 2,
    Swing = 3,
    Retract = 4,
    Fault = 5,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Tracking => "tracking",
            Phase::Committed => "committed",
            Phase::Swing => "swing",
            Phase::Retract => "retract",
            Phase::Fault => "fault",
        }
    }

    pub fn from_u32(value: u32) -> Option<Self> {
        [
            Phase::Idle,
            Phase::Tracking,
            Phase::Committed,
            Phase::Swing,
            Phase::Retract,
            Phase::Fault,
        ]
        .into_iter()
        .find(|p| *p as u32 == value)
    }
}

/// Fault bits of rallyd's telemetry.
pub mod faults {
    /// Joint states stopped or went stale: the arm is told to hold.
    pub const BACKEND_STALE: u32 = 1;
    /// A setpoint was not finite: the arm holds and the swing is abandoned.
    pub const NON_FINITE_SETPOINT: u32 = 1 << 1;
    /// The backend reports a fault.
    pub const BACKEND_FAULT: u32 = 1 << 2;

    pub const NAMES: [(u32, &str); 3] = [
        (BACKEND_STALE, "backend_stale"),
        (NON_FINITE_SETPOINT, "non_finite_setpoint"),
        (BACKEND_FAULT, "backend_fault"),
    ];

    /// The names of the bits set in `flags`.
    pub fn names(flags: u32) -> impl Iterator<Item = &'static str> {
        NAMES
            .into_iter()
            .filter(move |(bit, _)| flags & bit != 0)
            .map(|(_, name)| name)
    }
}

/// rallyd → operator, 10 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Telemetry {
    pub sequence: u64,
    pub timestamp_ns: u64,
    /// A `Phase` as u32.
    pub phase: u32,
    /// `faults` bits.
    pub faults: u32,
    pub policy_version: u64,
    pub ticks: u64,
    pub overruns: u64,
    /// Tick-start lateness against the deadline, µs.
    pub jitter_p50_us: f64,
    pub jitter_p99_us: f64,
    pub jitter_p999_us: f64,
    pub jitter_max_us: f64,
    /// How long the ticks that committed took (prediction, policy, ρ, conditioning), µs.
    pub commit_p99_us: f64,
    pub commit_max_us: f64,
    pub episodes: u64,
    /// The EKF's ball position, velocity and k (zeros when not tracking).
    pub ball: [f64; 7],
    /// τ_des of the next commit, x and y on the floor, m.
    pub target: [f64; 2],
}

/// rallyd → learner: one ball's episode.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct EpisodeReport {
    pub sequence: u64,
    pub timestamp_ns: u64,
    /// 1 when rallyd committed to a swing, 0 when it let the ball go (see `reason`).
    pub committed: u32,
    /// Why not: 0 committed, 1 out of reach, 2 tracker lost, 3 commit failed.
    pub reason: u32,
    pub policy_version: u64,
    /// s = [x_b; ẋ_b; T; τ_des].
    pub context: [f64; crate::hitting::CONTEXT_DIM],
    pub theta: [f64; 14],
    pub rho: [f64; 14],
    /// The predicted crossing: time (ns, backend clock) and position.
    pub predicted_time_ns: u64,
    pub predicted_position: [f64; 3],
    /// The EKF's ball and the racket head (forward kinematics of the measured joints),
    /// world frame, at the planned hitting time.
    pub ball_at_hit: [f64; 3],
    pub racket_at_hit: [f64; 3],
    /// 1 when the tracker saw the ball turn back after the hitting time.
    pub hit: u32,
    pub has_landing: u32,
    pub landing: [f64; 3],
    /// The thesis's cost (eq. 5.5).
    pub cost: f64,
}
