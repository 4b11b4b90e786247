//! Every service of a rally domain, stated once (docs/backend-contract.md has the same
//! table). Each service has exactly one publisher (or server): one backend per arm, one
//! controller, one tracker; iceoryx2 refuses a second.

use crate::messages::{
    BallObservation, BallTruth, BridgeStatus, EpisodeReport, JointCommand, JointState,
    LaunchRequest, LaunchResponse, PolicyAnswer, PolicyMessage, SimClock, SimEvent, TargetAnswer,
    TargetRequest, Telemetry,
};
use crate::service::{PubSub, RequestResponse};

/// Subscribers every pub-sub service has room for; clients of every request-response one.
pub const PEERS: usize = 16;

/// rallyd → backend, 500 Hz.
pub const JOINT_COMMAND: PubSub<JointCommand> =
    PubSub::new("rally/backend/command", 0, 64, 1, PEERS);
/// backend → rallyd, 500 Hz (and once at start: the history gives it to late joiners).
pub const JOINT_STATE: PubSub<JointState> = PubSub::new("rally/backend/state", 1, 64, 1, PEERS);
/// tracker feed → rallyd, 120 Hz.
pub const OBSERVATIONS: PubSub<BallObservation> =
    PubSub::new("rally/tracker/observations", 0, 64, 1, PEERS);
/// sim → tracker feed, scoring and the view, every control period: a second of it
/// buffered, so a subscriber that stalls (the view, logging) loses none.
pub const BALL_TRUTH: PubSub<BallTruth> = PubSub::new("rally/sim/ball", 1, 512, 1, PEERS);
/// sim → everyone in lockstep, every control period.
pub const SIM_CLOCK: PubSub<SimClock> = PubSub::new("rally/sim/clock", 1, 64, 1, PEERS);
/// sim → anyone: launches, crossings, contacts, landings.
pub const SIM_EVENTS: PubSub<SimEvent> = PubSub::new("rally/sim/events", 16, 64, 1, PEERS);
/// rallyd → operator, 10 Hz.
pub const TELEMETRY: PubSub<Telemetry> = PubSub::new("rally/daemon/telemetry", 1, 64, 1, PEERS);
/// rallyd → learner: one report per ball; the last 64 for whoever joins late.
pub const EPISODES: PubSub<EpisodeReport> = PubSub::new("rally/daemon/episodes", 64, 256, 1, PEERS);

/// bridge → operator, twice a second: its peers and what it refused.
pub const BRIDGE_STATUS: PubSub<BridgeStatus> = PubSub::new("rally/bridge/status", 1, 16, 1, PEERS);

/// operator / learner → sim: throw a ball.
pub const LAUNCH: RequestResponse<LaunchRequest, LaunchResponse> =
    RequestResponse::new("rally/sim/launch", 1, PEERS);
/// learner → rallyd: a new hitting policy, accepted or rejected with the reason.
pub const POLICY: RequestResponse<PolicyMessage, PolicyAnswer> =
    RequestResponse::new("rally/daemon/policy", 1, PEERS);
/// operator → rallyd: a new τ_des.
pub const TARGET: RequestResponse<TargetRequest, TargetAnswer> =
    RequestResponse::new("rally/daemon/target", 1, PEERS);
