//! `rally status` (rallyd's telemetry) and `rally episodes` (its episode reports).

use std::collections::BTreeMap;
use std::io::Write;
use std::time::Duration;

use anyhow::anyhow;
use rally_ipc::messages::{
    BridgeStatus, CommandRejection, DROP_REASONS, DropReason, EpisodeReason, EpisodeReport, Phase,
    ReturnFate, Telemetry, faults, status,
};
use rally_ipc::{services, to_seconds};
use serde::Serialize;

use super::link::{Link, RemoteArgs};
use rally_ipc::poll;
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// One JSON object instead of lines of text.
    #[arg(long)]
    json: bool,
    /// Wait this long for telemetry, s.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
    #[command(flatten)]
    remote: RemoteArgs,
}

/// What the backend says of rallyd's commands.
#[derive(Serialize)]
struct Backend {
    status: Vec<&'static str>,
    /// Its last rejection's reason ("none" once a command is accepted again).
    rejection: &'static str,
    rejections: u64,
    /// The last command sequence rallyd sent and the last the backend accepted.
    command_sequence: u64,
    accepted_sequence: u64,
}

#[derive(Serialize)]
struct Status {
    state: &'static str,
    /// The faults that hold now.
    faults: Vec<&'static str>,
    /// How often each fault was entered since rallyd started (only those entered).
    faults_entered: BTreeMap<&'static str, u64>,
    policy_version: u64,
    ticks: u64,
    overruns: u64,
    /// Lateness against the own timer's deadlines, µs; null when not measured (lockstep,
    /// clocked by the backend).
    jitter_p50_us: f64,
    jitter_p99_us: f64,
    jitter_p999_us: f64,
    jitter_max_us: f64,
    /// null before the first commit.
    commit_p99_us: f64,
    commit_max_us: f64,
    episodes: u64,
    returned: u64,
    time: f64,
    /// null when not tracking.
    ball: [f64; 7],
    /// The spin the filter flies the ball with, rad/s (0 from the 7-state filter; null
    /// when not tracking).
    ball_spin: [f64; 3],
    /// The drag prior each track starts from, mean and σ, 1/m.
    drag_prior: [f64; 2],
    /// How many balls it is taken from (0: the estimator config's).
    drag_prior_balls: u64,
    /// How late the arm follows rallyd's setpoints, s (null before a swing told it),
    /// and from how many swings.
    command_lag: f64,
    command_lag_swings: u64,
    /// τ_des of the next commit, m.
    target: [f64; 2],
    backend: Backend,
    /// What rallyd dropped, by reason (only the reasons with a count).
    dropped_states: BTreeMap<&'static str, u64>,
    dropped_observations: BTreeMap<&'static str, u64>,
    ipc_errors: u64,
    /// System allocations and frees on the loop thread since it started: 0 when healthy.
    loop_allocations: u64,
    /// The domain's bridge to the network, when one runs.
    bridge: Option<Bridge>,
}

/// What the domain's bridge says of itself.
#[derive(Serialize)]
struct Bridge {
    /// Peers connected through its authenticated (TLS) door and its open one.
    authenticated_peers: u32,
    open_peers: u32,
    /// Their Zenoh ids, authenticated ones first (the first eight).
    peers: Vec<String>,
    /// Commands refused: from peers that did not authenticate, or not accepted.
    refused: u64,
    /// TLS connections its authenticated door did not accept (no lab certificate).
    refused_handshakes: u64,
    exported: u64,
    imported: u64,
    answered: u64,
    unanswered: u64,
    malformed: u64,
}

impl From<&BridgeStatus> for Bridge {
    fn from(s: &BridgeStatus) -> Self {
        Self {
            authenticated_peers: s.authenticated_peers,
            open_peers: s.open_peers,
            peers: s.peer_ids().map(str::to_owned).collect(),
            refused: s.refused,
            refused_handshakes: s.refused_handshakes,
            exported: s.exported,
            imported: s.imported,
            answered: s.answered,
            unanswered: s.unanswered,
            malformed: s.malformed,
        }
    }
}

impl Bridge {
    fn print(&self, out: &mut impl Write) -> Result<(), Failure> {
        writeln!(
            out,
            "bridge: {} authenticated and {} open peers ({}), {} commands and {} TLS handshakes refused; {} exported, {} imported, {} answered, {} unanswered, {} malformed",
            self.authenticated_peers,
            self.open_peers,
            list(&self.peers.iter().map(String::as_str).collect::<Vec<_>>()),
            self.refused,
            self.refused_handshakes,
            self.exported,
            self.imported,
            self.answered,
            self.unanswered,
            self.malformed
        )?;
        Ok(())
    }
}

/// The bridge's newest status, if a bridge runs: here its service keeps the last, which
/// a new subscriber gets at the bridge's next one; remotely the next one comes. It
/// publishes twice a second.
fn bridge_status(link: &Link) -> Result<Option<Bridge>, Failure> {
    if !link.has_publisher(&services::BRIDGE_STATUS)? {
        return Ok(None);
    }
    let feed = link.subscribe(&services::BRIDGE_STATUS)?;
    let newest = poll(Duration::from_millis(1200), || {
        feed.receive("the bridge's status")
    })?;
    Ok(newest.as_ref().map(Bridge::from))
}

/// The reasons with a count.
fn by_reason(counts: &[u64; DROP_REASONS]) -> BTreeMap<&'static str, u64> {
    DropReason::ALL
        .iter()
        .filter(|r| counts[**r as usize] > 0)
        .map(|r| (r.name(), counts[*r as usize]))
        .collect()
}

/// The names of a joint state's status bits.
fn backend_status(bits: u32) -> Vec<&'static str> {
    [
        (status::TRACKING, "tracking"),
        (status::HOLDING, "holding"),
        (status::COMMAND_TIMEOUT, "command_timeout"),
        (status::REJECTED, "rejected"),
        (status::FAULT, "fault"),
    ]
    .into_iter()
    .filter(|(bit, _)| bits & bit != 0)
    .map(|(_, name)| name)
    .collect()
}

/// A number as text, "–" when not measured.
fn shown(value: f64) -> String {
    if value.is_finite() {
        format!("{value:.0}")
    } else {
        "–".to_owned()
    }
}

/// Telemetry's drag prior in words: `k … ± … 1/m` and where it comes from.
pub fn drag_prior([k, sigma]: [f64; 2], balls: u64) -> String {
    match balls {
        0 => format!("k {k:.4} ± {sigma:.4} 1/m (the estimator config's)"),
        n => format!("k {k:.4} ± {sigma:.4} 1/m (from the last {n} balls)"),
    }
}

/// Telemetry's command lag in words: `… ms (from the last … swings)`.
pub fn command_lag(lag: f64, swings: u64) -> String {
    if lag.is_finite() {
        format!("{:.1} ms (from {swings} swings)", lag * 1e3)
    } else {
        "– (no swing has told it yet)".to_owned()
    }
}

pub fn status(args: &StatusArgs) -> Result<(), Failure> {
    let link = Link::open(&args.remote, "rally-status")?;
    let feed = link.subscribe(&services::TELEMETRY)?;
    let t = poll(Duration::from_secs_f64(args.timeout.max(0.0)), || {
        feed.receive("telemetry")
    })?
    .ok_or_else(|| {
        Failure::Failed(anyhow!(
            "no telemetry within {} s: is rallyd running?",
            args.timeout
        ))
    })?;
    let status = Status::of(&t, bridge_status(&link)?);
    let mut out = std::io::stdout().lock();
    if args.json {
        let line = serde_json::to_string(&status).map_err(|e| Failure::Failed(e.into()))?;
        writeln!(out, "{line}")?;
        return Ok(());
    }
    status.print(&mut out)
}

/// Names, or "none".
fn list(items: &[&str]) -> String {
    if items.is_empty() {
        "none".to_owned()
    } else {
        items.join(", ")
    }
}

/// Counts by name ("3 stale, 1 future"), or "none".
fn counts(map: &BTreeMap<&str, u64>) -> String {
    if map.is_empty() {
        "none".to_owned()
    } else {
        map.iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl Status {
    fn of(t: &Telemetry, bridge: Option<Bridge>) -> Self {
        Status {
            state: t.phase().map_or("unknown", Phase::name),
            faults: faults::names(t.faults).collect(),
            faults_entered: faults::NAMES
                .iter()
                .zip(t.fault_counts)
                .filter(|(_, count)| *count > 0)
                .map(|((_, name), count)| (*name, count))
                .collect(),
            policy_version: t.policy_version,
            ticks: t.ticks,
            overruns: t.overruns,
            jitter_p50_us: t.jitter_p50_us,
            jitter_p99_us: t.jitter_p99_us,
            jitter_p999_us: t.jitter_p999_us,
            jitter_max_us: t.jitter_max_us,
            commit_p99_us: t.commit_p99_us,
            commit_max_us: t.commit_max_us,
            episodes: t.episodes,
            returned: t.returned,
            time: to_seconds(t.timestamp_ns),
            ball: t.ball,
            ball_spin: t.ball_spin,
            drag_prior: t.drag_prior,
            drag_prior_balls: t.drag_prior_balls,
            command_lag: t.command_lag,
            command_lag_swings: t.command_lag_swings,
            target: t.target,
            backend: Backend {
                status: backend_status(t.backend_status),
                rejection: CommandRejection::from_u32(t.backend_rejection)
                    .map_or("unknown", CommandRejection::name),
                rejections: t.backend_rejections,
                command_sequence: t.command_sequence,
                accepted_sequence: t.accepted_sequence,
            },
            dropped_states: by_reason(&t.dropped_states),
            dropped_observations: by_reason(&t.dropped_observations),
            ipc_errors: t.ipc_errors,
            loop_allocations: t.loop_allocations,
            bridge,
        }
    }

    /// The status as lines of text.
    fn print(&self, out: &mut impl Write) -> Result<(), Failure> {
        writeln!(
            out,
            "rallyd {} (faults: {}), policy v{}, {} ticks, {} overruns, jitter p50 {} µs p99 {} µs max {} µs, commit p99 {} µs, {} episodes ({} returned), τ_des ({}, {}) m",
            self.state,
            list(&self.faults),
            self.policy_version,
            self.ticks,
            self.overruns,
            shown(self.jitter_p50_us),
            shown(self.jitter_p99_us),
            shown(self.jitter_max_us),
            shown(self.commit_p99_us),
            self.episodes,
            self.returned,
            self.target[0],
            self.target[1]
        )?;
        if self.ball.iter().all(|v| v.is_finite()) {
            let b = &self.ball;
            let w = self.ball_spin.map(|w| if w.is_finite() { w } else { 0.0 });
            writeln!(
                out,
                "ball at ({:.2}, {:.2}, {:.2}) m, ({:.2}, {:.2}, {:.2}) m/s, spin ({:.0}, {:.0}, {:.0}) rad/s",
                b[0], b[1], b[2], b[3], b[4], b[5], w[0], w[1], w[2]
            )?;
        }
        writeln!(
            out,
            "drag prior {}",
            drag_prior(self.drag_prior, self.drag_prior_balls)
        )?;
        writeln!(
            out,
            "command lag {}",
            command_lag(self.command_lag, self.command_lag_swings)
        )?;
        writeln!(
            out,
            "faults entered since start: {}",
            counts(&self.faults_entered)
        )?;
        writeln!(
            out,
            "backend: {}, last rejection {}, {} rejected; commands sent up to {}, accepted up to {}",
            list(&self.backend.status),
            self.backend.rejection,
            self.backend.rejections,
            self.backend.command_sequence,
            self.backend.accepted_sequence
        )?;
        writeln!(
            out,
            "dropped: states {}; observations {}; {} IPC errors; {} loop allocations",
            counts(&self.dropped_states),
            counts(&self.dropped_observations),
            self.ipc_errors,
            self.loop_allocations
        )?;
        if let Some(bridge) = &self.bridge {
            bridge.print(out)?;
        }
        Ok(())
    }
}

#[derive(Debug, clap::Args)]
pub struct EpisodesArgs {
    /// Stop after this many reports.
    #[arg(long, default_value_t = 1)]
    count: usize,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    #[command(flatten)]
    remote: RemoteArgs,
}

/// An episode report as JSON shows it.
#[derive(Serialize)]
pub struct Episode {
    sequence: u64,
    t: f64,
    committed: bool,
    reason: &'static str,
    policy_version: u64,
    context: [f64; rally_core::hitting::CONTEXT_DIM],
    /// The ball's spin as rallyd's filter estimated it (the state's last three), rad/s.
    spin: [f64; 3],
    theta: [f64; 14],
    rho: [f64; 14],
    predicted_t: f64,
    predicted_p: [f64; 3],
    ball_at_hit: [f64; 3],
    racket_at_hit: [f64; 3],
    hit: bool,
    landing: Option<[f64; 3]>,
    cost: f64,
    /// Over the net and in, as the outgoing track's flight says.
    returned: bool,
    /// "in", "out", "net", "short" or "unjudged".
    fate: &'static str,
    judged_landing: Option<[f64; 3]>,
    /// From τ_des, m.
    landing_error: Option<f64>,
}

impl From<&EpisodeReport> for Episode {
    fn from(r: &EpisodeReport) -> Self {
        Self {
            sequence: r.sequence,
            t: to_seconds(r.timestamp_ns),
            committed: r.is_committed(),
            reason: r.reason().map_or("unknown", EpisodeReason::name),
            policy_version: r.policy_version,
            context: r.context,
            spin: std::array::from_fn(|i| r.context[rally_core::hitting::SPIN_INDICES.start + i]),
            theta: r.theta,
            rho: r.rho,
            predicted_t: to_seconds(r.predicted_time_ns),
            predicted_p: r.predicted_position,
            ball_at_hit: r.ball_at_hit,
            racket_at_hit: r.racket_at_hit,
            hit: r.was_hit(),
            landing: r.seen_landing(),
            cost: r.cost,
            returned: r.is_returned(),
            fate: r.fate().map_or("unknown", ReturnFate::name),
            judged_landing: r.judged_landing[0].is_finite().then_some(r.judged_landing),
            landing_error: r.landing_error.is_finite().then_some(r.landing_error),
        }
    }
}

/// Prints rallyd's episode reports as JSON lines: the last ones rallyd kept for late
/// subscribers (up to 64; remotely none: the network keeps no history), then the new
/// ones as they come, until `--count` of them; fewer within `--timeout` is a failure that
/// says how many came.
pub fn episodes(args: &EpisodesArgs) -> Result<(), Failure> {
    let link = Link::open(&args.remote, "rally-episodes")?;
    let feed = link.subscribe(&services::EPISODES)?;
    let mut out = std::io::stdout().lock();
    let mut seen = 0;
    let done = poll(Duration::from_secs_f64(args.timeout.max(0.0)), || {
        while let Some(r) = feed.receive("episodes")? {
            let episode = Episode::from(&r);
            writeln!(
                out,
                "{}",
                serde_json::to_string(&episode).map_err(|e| Failure::Failed(e.into()))?
            )?;
            seen += 1;
            if seen >= args.count {
                return Ok(Some(()));
            }
        }
        Ok(None)
    })?;
    match done {
        Some(()) => Ok(()),
        None => Err(Failure::Failed(anyhow!(
            "{seen} of {} episode reports within {} s: is rallyd running, and are balls thrown?",
            args.count,
            args.timeout
        ))),
    }
}
