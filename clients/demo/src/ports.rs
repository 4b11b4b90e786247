//! The demo's iceoryx2 ports into the stack, and what rallyd's telemetry says.

use rally_ipc::messages::{
    BallObservation, DropReason, EpisodeReport, LaunchRequest, LaunchResponse, Phase, SimEvent,
    Telemetry,
};
use rally_ipc::{Client, Node, Subscriber, ipc_failure, services};
use rally_program::failure::Failure;

pub struct Ports {
    pub events: Subscriber<SimEvent>,
    pub observations: Subscriber<BallObservation>,
    pub episodes: Subscriber<EpisodeReport>,
    telemetry: Subscriber<Telemetry>,
    pub launcher: Client<LaunchRequest, LaunchResponse>,
}

impl Ports {
    pub fn open(node: &Node) -> Result<Self, Failure> {
        let launcher = rally_cli::live::launch::launch_client(node)?;
        Ok(Self {
            events: services::SIM_EVENTS.subscriber(node)?,
            observations: services::OBSERVATIONS.subscriber(node)?,
            episodes: services::EPISODES.subscriber(node)?,
            telemetry: services::TELEMETRY.subscriber(node)?,
            launcher,
        })
    }

    /// rallyd's next telemetry sample, if one is waiting.
    pub fn telemetry(&mut self) -> Result<Option<Telemetry>, Failure> {
        self.telemetry
            .receive()
            .map(|s| s.map(|s| *s))
            .map_err(ipc_failure("telemetry"))
    }
}

/// What rallyd's last telemetry says about why it is not idle: its phase, its faults and
/// the joint states it dropped, by reason.
pub fn why_not_idle(telemetry: Option<Telemetry>) -> String {
    let Some(t) = telemetry else {
        return "no telemetry from it".into();
    };
    let phase = Phase::from_u32(t.phase).map_or("unknown", Phase::name);
    let faults: Vec<_> = rally_ipc::messages::faults::names(t.faults).collect();
    let dropped: Vec<_> = DropReason::ALL
        .iter()
        .filter(|r| t.dropped_states[**r as usize] > 0)
        .map(|r| format!("{} {}", r.name(), t.dropped_states[*r as usize]))
        .collect();
    format!(
        "it is in {phase}; faults: {}; joint states dropped: {}",
        faults.join(", "),
        if dropped.is_empty() {
            "none".into()
        } else {
            dropped.join(", ")
        }
    )
}
