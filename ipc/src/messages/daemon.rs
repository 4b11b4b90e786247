//! What rallyd publishes and serves besides joint commands: telemetry, episode reports,
//! and the target it returns balls to.

use iceoryx2::prelude::ZeroCopySend;
use rally_core::hitting::{ACTION_DIM, CONTEXT_DIM};
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use super::reason::{self, REASON_BYTES};

/// rallyd's episode phase, as in telemetry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Phase {
    /// At rest, no ball.
    Idle = 0,
    /// A ball is tracked; no swing yet.
    Tracking = 1,
    /// The tick that committed to a swing (its first setpoint).
    Committed = 2,
    /// Playing the conditioned stroke.
    Swing = 3,
    /// Going back to rest.
    Retract = 4,
    /// A fault holds: the arm is braked and held.
    Fault = 5,
}

impl Phase {
    /// Every phase, in the order of their values.
    pub const ALL: [Self; 6] = [
        Self::Idle,
        Self::Tracking,
        Self::Committed,
        Self::Swing,
        Self::Retract,
        Self::Fault,
    ];

    /// The phase's name as `rally status` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Tracking => "tracking",
            Self::Committed => "committed",
            Self::Swing => "swing",
            Self::Retract => "retract",
            Self::Fault => "fault",
        }
    }

    /// The phase of wire value `value`, if it is one.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|p| *p as u32 == value)
    }
}

/// Fault bits of rallyd's telemetry: while any is set, rallyd stops the arm (it brakes
/// within its limits, then holds where it stopped). Bit k is kind k of `fault_counts`.
pub mod faults {
    /// Joint states stopped or went stale.
    pub const BACKEND_STALE: u32 = 1;
    /// A setpoint was not finite: the swing is abandoned.
    pub const NON_FINITE_SETPOINT: u32 = 1 << 1;
    /// The backend reports FAULT.
    pub const BACKEND_FAULT: u32 = 1 << 2;
    /// The backend rejects rallyd's commands (its reason: `Telemetry::backend_rejection`).
    pub const COMMANDS_REJECTED: u32 = 1 << 3;
    /// The backend accepted a command sequence rallyd never sent: another controller
    /// commands the arm (or left its sequence where rallyd cannot follow, u64::MAX).
    pub const FOREIGN_COMMANDS: u32 = 1 << 4;
    /// Joint states come from two backends at once.
    pub const SECOND_BACKEND: u32 = 1 << 5;
    /// Sending or receiving on a service failed.
    pub const IPC: u32 = 1 << 6;

    /// How many kinds there are: the bits 1 << 0 to 1 << (FAULT_KINDS − 1).
    pub const FAULT_KINDS: usize = 7;

    /// Each fault's bit and name, in bit order.
    pub const NAMES: [(u32, &str); FAULT_KINDS] = [
        (BACKEND_STALE, "backend_stale"),
        (NON_FINITE_SETPOINT, "non_finite_setpoint"),
        (BACKEND_FAULT, "backend_fault"),
        (COMMANDS_REJECTED, "commands_rejected"),
        (FOREIGN_COMMANDS, "foreign_commands"),
        (SECOND_BACKEND, "second_backend"),
        (IPC, "ipc"),
    ];

    /// The names of the bits set in `flags`.
    pub fn names(flags: u32) -> impl Iterator<Item = &'static str> {
        NAMES
            .into_iter()
            .filter(move |(bit, _)| flags & bit != 0)
            .map(|(_, name)| name)
    }
}

/// Why rallyd dropped a joint state or an observation before it reached the filter or
/// the safety layer; telemetry counts each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum DropReason {
    /// A NaN or an infinity.
    NonFinite = 0,
    /// Outside what the arm or the room allows (joint ranges, speeds, the tracked volume).
    OutOfBounds = 1,
    /// Not newer than the last one taken (sequence or timestamp).
    OutOfOrder = 2,
    /// Stamped further ahead than the clocks allow.
    FromTheFuture = 3,
    /// From a second publisher while the first is alive.
    SecondPublisher = 4,
    /// Beyond the observations one tick takes in (a flood).
    OverBudget = 5,
}

/// How many [`DropReason`]s there are: the length of the dropped counts.
pub const DROP_REASONS: usize = 6;

impl DropReason {
    /// Every reason, in the order of their values.
    pub const ALL: [Self; DROP_REASONS] = [
        Self::NonFinite,
        Self::OutOfBounds,
        Self::OutOfOrder,
        Self::FromTheFuture,
        Self::SecondPublisher,
        Self::OverBudget,
    ];

    /// The reason's name as `rally status` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::NonFinite => "non_finite",
            Self::OutOfBounds => "out_of_bounds",
            Self::OutOfOrder => "out_of_order",
            Self::FromTheFuture => "from_the_future",
            Self::SecondPublisher => "second_publisher",
            Self::OverBudget => "over_budget",
        }
    }
}

/// rallyd → operator, 10 Hz and at once when the phase or the faults change.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v5::Telemetry")]
#[repr(C)]
pub struct Telemetry {
    /// Strictly increasing, one per sample.
    pub sequence: u64,
    /// The backend's clock at the tick, ns.
    pub timestamp_ns: u64,
    /// A [`Phase`] as u32.
    pub phase: u32,
    /// [`faults`] bits: the faults that hold the arm now.
    pub faults: u32,
    /// The version of the policy rallyd plays.
    pub policy_version: u64,
    /// Loop ticks since rallyd started.
    pub ticks: u64,
    /// Ticks that started after the next one's deadline.
    pub overruns: u64,
    /// Tick-start lateness against the deadline, µs (NaN: not measured — no own timer).
    pub jitter_p50_us: f64,
    /// The 99th percentile of that lateness, µs.
    pub jitter_p99_us: f64,
    /// The 99.9th percentile, µs.
    pub jitter_p999_us: f64,
    /// The largest, µs.
    pub jitter_max_us: f64,
    /// How long the ticks that committed took (prediction, policy, ρ, conditioning), µs
    /// (NaN before the first commit).
    pub commit_p99_us: f64,
    /// The longest committing tick, µs.
    pub commit_max_us: f64,
    /// Episodes reported since rallyd started.
    pub episodes: u64,
    /// Of those, the hit balls returned: over the net and in.
    pub returned: u64,
    /// The EKF's ball position, velocity and k (NaN when not tracking).
    pub ball: [f64; 7],
    /// τ_des of the next commit, x and y on the floor, m.
    pub target: [f64; 2],
    /// The newest joint state's status bits and last rejection, as the backend sent them.
    pub backend_status: u32,
    /// The backend's last rejection ([`super::CommandRejection`] as u32).
    pub backend_rejection: u32,
    /// Commands the backend has rejected since it started.
    pub backend_rejections: u64,
    /// The last command sequence rallyd sent, and the last the backend accepted.
    pub command_sequence: u64,
    /// The last command sequence the backend accepted.
    pub accepted_sequence: u64,
    /// Joint states and observations dropped, by [`DropReason`].
    pub dropped_states: [u64; DROP_REASONS],
    /// Observations dropped, by [`DropReason`].
    pub dropped_observations: [u64; DROP_REASONS],
    /// Failed sends and receives.
    pub ipc_errors: u64,
    /// Allocations and frees the loop thread made in the system allocator since it
    /// started ticking: 0 in a healthy run.
    pub loop_allocations: u64,
    /// Times each fault was entered since rallyd started, by bit position ([`faults`]).
    pub fault_counts: [u64; faults::FAULT_KINDS],
    /// The spin the filter flies the ball with, rad/s (0 from the 7-state filter; NaN
    /// when not tracking).
    pub ball_spin: [f64; 3],
    /// The drag prior each track starts from, mean and σ, 1/m: what the last balls'
    /// tracks ended with, or the estimator config's while too few have.
    pub drag_prior: [f64; 2],
    /// How many balls that prior is taken from (0: the configured one).
    pub drag_prior_balls: u64,
    /// How late the arm follows rallyd's setpoints, s, as its swings told (NaN before
    /// the first): with `[control] lead_commands`, strokes are played this much early.
    pub command_lag: f64,
    /// How many swings that lag is learned from.
    pub command_lag_swings: u64,
}

impl Telemetry {
    /// The phase, if `phase` is one ([`Phase`]).
    pub fn phase(&self) -> Option<Phase> {
        Phase::from_u32(self.phase)
    }
}

/// Why an episode ended the way it did (`EpisodeReport::reason`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EpisodeReason {
    /// rallyd swung at the ball.
    Committed = 0,
    /// The predicted crossing lies outside the area the arm swings at, or the ball was
    /// tracked too late to swing in time.
    OutOfReach = 1,
    /// The tracker went silent before the commit.
    TrackerLost = 2,
    /// The policy or the ProMP could not make a stroke.
    CommitFailed = 3,
    /// A fault ended the episode (the backend stalled, rejected, faulted…).
    Fault = 4,
}

impl EpisodeReason {
    /// Every reason, in the order of their values.
    pub const ALL: [Self; 5] = [
        Self::Committed,
        Self::OutOfReach,
        Self::TrackerLost,
        Self::CommitFailed,
        Self::Fault,
    ];

    /// The reason of wire value `value`, if it is one.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == value)
    }

    /// The reason's name as `rally episodes` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Committed => "committed",
            Self::OutOfReach => "out of reach",
            Self::TrackerLost => "tracker lost",
            Self::CommitFailed => "commit failed",
            Self::Fault => "fault",
        }
    }
}

/// How a hit ball's flight ends (`EpisodeReport::fate`), judged against the court.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum ReturnFate {
    /// Not judged: not hit, or not seen long enough after the hit.
    Unjudged = 0,
    /// Over the net and into the opponent's half: returned.
    In = 1,
    /// Over (or around) the net, landing outside the opponent's half.
    Out = 2,
    /// Into the net.
    Net = 3,
    /// Down on the robot's own side without reaching the net.
    Short = 4,
}

impl ReturnFate {
    /// Every fate, in the order of their values.
    pub const ALL: [Self; 5] = [Self::Unjudged, Self::In, Self::Out, Self::Net, Self::Short];

    /// The fate of wire value `value`, if it is one.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == value)
    }

    /// The fate's name as `rally episodes` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unjudged => "unjudged",
            Self::In => "in",
            Self::Out => "out",
            Self::Net => "net",
            Self::Short => "short",
        }
    }
}

/// rallyd → learner: one ball's episode.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v2::EpisodeReport")]
#[repr(C)]
pub struct EpisodeReport {
    /// Strictly increasing, one per report.
    pub sequence: u64,
    /// When the episode ended, on the backend's clock, ns.
    pub timestamp_ns: u64,
    /// 1 when rallyd committed to a swing, 0 when it did not (see `reason`).
    pub committed: u32,
    /// An [`EpisodeReason`] as u32.
    pub reason: u32,
    /// The version of the policy that played (or would have played) this ball.
    pub policy_version: u64,
    /// s = [x_b; ẋ_b; T; τ_des; ω_b] for this ball's predicted crossing.
    #[serde(with = "super::nan::array")]
    pub context: [f64; CONTEXT_DIM],
    /// θ and ρ of the swing (NaN without one).
    #[serde(with = "super::nan::array")]
    pub theta: [f64; ACTION_DIM],
    /// ρ = [q_hit; q̇_hit], the meta-parameters θ maps to (NaN without a swing).
    #[serde(with = "super::nan::array")]
    pub rho: [f64; ACTION_DIM],
    /// The predicted crossing: time (ns, backend clock) and position.
    pub predicted_time_ns: u64,
    /// The predicted crossing's position, world frame, m.
    #[serde(with = "super::nan::array")]
    pub predicted_position: [f64; 3],
    /// The EKF's ball and the racket head (forward kinematics of the measured joints),
    /// world frame, at the planned hitting time (NaN: not measured).
    #[serde(with = "super::nan::array")]
    pub ball_at_hit: [f64; 3],
    /// The racket head at the planned hitting time, world frame, m.
    #[serde(with = "super::nan::array")]
    pub racket_at_hit: [f64; 3],
    /// 1 when the tracker saw the ball turn back after the hitting time.
    pub hit: u32,
    /// 1 when the tracker saw the returned ball reach the floor (then `landing` holds where).
    pub has_landing: u32,
    /// Where the tracker saw the ball land, world frame, m (NaN: not seen).
    #[serde(with = "super::nan::array")]
    pub landing: [f64; 3],
    /// The episode's cost: eq. 5.5 with a return as what a hit was — 100 × the L1 miss
    /// at the hit, plus the judged landing's L1 distance from τ_des if returned, else 10.
    #[serde(with = "super::nan::scalar")]
    pub cost: f64,
    /// 1 when the hit ball was returned: over the net and into the opponent's half.
    pub returned: u32,
    /// A [`ReturnFate`] as u32: how the hit ball's flight ends, judged from its outgoing
    /// track (0: not judged — not hit, or not seen long enough after the hit).
    pub fate: u32,
    /// Where that flight first reaches the floor (NaN: into the net, or not judged).
    #[serde(with = "super::nan::array")]
    pub judged_landing: [f64; 3],
    /// Its distance from τ_des on the floor, m (NaN without a judged landing).
    #[serde(with = "super::nan::scalar")]
    pub landing_error: f64,
}

impl EpisodeReport {
    /// A report with nothing measured: every measurement NaN, no hit, no landing.
    pub fn empty() -> Self {
        Self {
            sequence: 0,
            timestamp_ns: 0,
            committed: 0,
            reason: 0,
            policy_version: 0,
            context: [f64::NAN; CONTEXT_DIM],
            theta: [f64::NAN; ACTION_DIM],
            rho: [f64::NAN; ACTION_DIM],
            predicted_time_ns: 0,
            predicted_position: [f64::NAN; 3],
            ball_at_hit: [f64::NAN; 3],
            racket_at_hit: [f64::NAN; 3],
            hit: 0,
            has_landing: 0,
            landing: [f64::NAN; 3],
            cost: f64::NAN,
            returned: 0,
            fate: 0,
            judged_landing: [f64::NAN; 3],
            landing_error: f64::NAN,
        }
    }

    /// Why the episode ended, if `reason` is one ([`EpisodeReason`]).
    pub fn reason(&self) -> Option<EpisodeReason> {
        EpisodeReason::from_u32(self.reason)
    }

    /// How rallyd judged the return, if `fate` is one ([`ReturnFate`]).
    pub fn fate(&self) -> Option<ReturnFate> {
        ReturnFate::from_u32(self.fate)
    }

    /// rallyd swung at this ball.
    pub fn is_committed(&self) -> bool {
        self.committed == 1
    }

    /// The racket met the ball.
    pub fn was_hit(&self) -> bool {
        self.hit == 1
    }

    /// rallyd judged the return over the net and in.
    pub fn is_returned(&self) -> bool {
        self.returned == 1
    }

    /// Where the ball was seen to land, if it was.
    pub fn seen_landing(&self) -> Option<[f64; 3]> {
        (self.has_landing == 1).then_some(self.landing)
    }

    /// Whether `other` is the same report, bit for bit (NaN, "not measured", equals
    /// itself here, unlike under `==`).
    pub fn same_as(&self, other: &Self) -> bool {
        let bits = |r: &Self| {
            let floats = r
                .context
                .iter()
                .chain(&r.theta)
                .chain(&r.rho)
                .chain(&r.predicted_position)
                .chain(&r.ball_at_hit)
                .chain(&r.racket_at_hit)
                .chain(&r.landing)
                .chain(&r.judged_landing)
                .chain([&r.cost, &r.landing_error])
                .map(|v| v.to_bits());
            (
                [
                    r.sequence,
                    r.timestamp_ns,
                    r.policy_version,
                    r.predicted_time_ns,
                ],
                [
                    r.committed,
                    r.reason,
                    r.hit,
                    r.has_landing,
                    r.returned,
                    r.fate,
                ],
                floats.collect::<Vec<u64>>(),
            )
        };
        bits(self) == bits(other)
    }
}

/// operator / learner → rallyd: return the balls to τ_des = (x, y) on the floor, world,
/// m, from the next commit on (`rally/daemon/target`, request-response).
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::TargetRequest")]
#[repr(C)]
pub struct TargetRequest {
    /// τ_des, x and y on the floor, world frame, m.
    pub target: [f64; 2],
}

/// rallyd → requester.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v2::TargetAnswer")]
#[repr(C)]
pub struct TargetAnswer {
    /// 0 when refused: a target that is not finite or further than
    /// `rally_core::hitting::MAX_TARGET` from the world's origin, one while another
    /// waits for the loop, or (through a bridge) one from a peer it does not take
    /// commands from.
    pub accepted: u32,
    /// The target of the next commit: the new one, or the old one when refused.
    pub target: [f64; 2],
    /// Why it was refused, UTF-8, zero-padded.
    #[serde(with = "BigArray")]
    pub reason: [u8; REASON_BYTES],
}

impl TargetAnswer {
    /// rallyd took the target.
    pub fn is_accepted(&self) -> bool {
        self.accepted == 1
    }

    /// Taken: `target` applies from the next commit.
    pub fn accepted(target: [f64; 2]) -> Self {
        Self {
            accepted: 1,
            target,
            reason: [0; REASON_BYTES],
        }
    }

    /// Rejected for `reason`; `target` stays.
    pub fn rejected(target: [f64; 2], reason: &str) -> Self {
        Self {
            accepted: 0,
            target,
            reason: reason::encode(reason),
        }
    }

    /// Why it was refused (empty when taken).
    pub fn reason(&self) -> &str {
        reason::decode(&self.reason)
    }
}

#[cfg(test)]
mod layout {
    //! The layouts docs/backend-contract.md gives another language, held to the code.
    use core::mem::{align_of, offset_of, size_of};

    use super::*;

    #[test]
    fn the_documented_layouts_are_the_code_s() {
        assert_eq!((size_of::<Telemetry>(), align_of::<Telemetry>()), (448, 8));
        let telemetry = [
            offset_of!(Telemetry, phase),
            offset_of!(Telemetry, faults),
            offset_of!(Telemetry, policy_version),
            offset_of!(Telemetry, jitter_p50_us),
            offset_of!(Telemetry, commit_p99_us),
            offset_of!(Telemetry, episodes),
            offset_of!(Telemetry, returned),
            offset_of!(Telemetry, ball),
            offset_of!(Telemetry, target),
            offset_of!(Telemetry, backend_status),
            offset_of!(Telemetry, backend_rejections),
            offset_of!(Telemetry, command_sequence),
            offset_of!(Telemetry, dropped_states),
            offset_of!(Telemetry, dropped_observations),
            offset_of!(Telemetry, ipc_errors),
            offset_of!(Telemetry, loop_allocations),
            offset_of!(Telemetry, fault_counts),
            offset_of!(Telemetry, ball_spin),
            offset_of!(Telemetry, drag_prior),
            offset_of!(Telemetry, drag_prior_balls),
            offset_of!(Telemetry, command_lag),
            offset_of!(Telemetry, command_lag_swings),
        ];
        assert_eq!(
            telemetry,
            [
                16, 20, 24, 48, 80, 96, 104, 112, 168, 184, 192, 200, 216, 264, 312, 320, 328, 384,
                408, 424, 432, 440
            ]
        );
        assert_eq!(
            (size_of::<EpisodeReport>(), align_of::<EpisodeReport>()),
            (512, 8)
        );
        let report = [
            offset_of!(EpisodeReport, committed),
            offset_of!(EpisodeReport, reason),
            offset_of!(EpisodeReport, policy_version),
            offset_of!(EpisodeReport, context),
            offset_of!(EpisodeReport, theta),
            offset_of!(EpisodeReport, rho),
            offset_of!(EpisodeReport, predicted_time_ns),
            offset_of!(EpisodeReport, predicted_position),
            offset_of!(EpisodeReport, ball_at_hit),
            offset_of!(EpisodeReport, racket_at_hit),
            offset_of!(EpisodeReport, hit),
            offset_of!(EpisodeReport, has_landing),
            offset_of!(EpisodeReport, landing),
            offset_of!(EpisodeReport, cost),
            offset_of!(EpisodeReport, returned),
            offset_of!(EpisodeReport, fate),
            offset_of!(EpisodeReport, judged_landing),
            offset_of!(EpisodeReport, landing_error),
        ];
        assert_eq!(
            report,
            [
                16, 20, 24, 32, 128, 240, 352, 360, 384, 408, 432, 436, 440, 464, 472, 476, 480,
                504
            ]
        );
    }
}
