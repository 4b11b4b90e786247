//! `rally status` (rallyd's telemetry) and `rally episodes` (its episode reports).

use std::io::Write;
use std::time::Duration;

use anyhow::anyhow;
use rally_core::ipc::messages::{EpisodeReport, Phase, Telemetry, faults, to_seconds};
use rally_core::ipc::services;
use serde::Serialize;

use super::{ipc_failure, node, poll, subscriber};
use crate::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// One JSON object instead of lines of text.
    #[arg(long)]
    json: bool,
    /// Wait this long for telemetry, s.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
}

#[derive(Serialize)]
struct Status {
    state: &'static str,
    faults: Vec<&'static str>,
    policy_version: u64,
    ticks: u64,
    overruns: u64,
    jitter_p50_us: f64,
    jitter_p99_us: f64,
    jitter_p999_us: f64,
    jitter_max_us: f64,
    commit_p99_us: f64,
    commit_max_us: f64,
    episodes: u64,
    time: f64,
    ball: [f64; 7],
    /// τ_des of the next commit, m.
    target: [f64; 2],
}

pub fn status(args: &StatusArgs) -> Result<(), Failure> {
    let node = node("rally-status")?;
    let subscriber = subscriber::<Telemetry>(&node, services::TELEMETRY, 1)?;
    let t = poll(Duration::from_secs_f64(args.timeout.max(0.0)), || {
        subscriber
            .receive()
            .map(|s| s.map(|s| *s))
            .map_err(|e| ipc_failure("telemetry")(&e))
    })?
    .ok_or_else(|| {
        Failure::Failed(anyhow!(
            "no telemetry within {} s: is rallyd running?",
            args.timeout
        ))
    })?;
    let status = Status {
        state: Phase::from_u32(t.phase).map_or("unknown", Phase::name),
        faults: faults::names(t.faults).collect(),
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
        time: to_seconds(t.timestamp_ns),
        ball: t.ball,
        target: t.target,
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&status).map_err(|e| Failure::Failed(e.into()))?
        )?;
    } else {
        writeln!(
            out,
            "rallyd {} (faults: {}), policy v{}, {} ticks, {} overruns, jitter p50 {:.0} µs p99 {:.0} µs max {:.0} µs, commit p99 {:.0} µs, {} episodes, τ_des ({}, {}) m",
            status.state,
            if status.faults.is_empty() {
                "none".to_owned()
            } else {
                status.faults.join(", ")
            },
            status.policy_version,
            status.ticks,
            status.overruns,
            status.jitter_p50_us,
            status.jitter_p99_us,
            status.jitter_max_us,
            status.commit_p99_us,
            status.episodes,
            status.target[0],
            status.target[1]
        )?;
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct EpisodesArgs {
    /// Stop after this many reports.
    #[arg(long, default_value_t = 1)]
    count: usize,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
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
    theta: [f64; 14],
    rho: [f64; 14],
    predicted_t: f64,
    predicted_p: [f64; 3],
    ball_at_hit: [f64; 3],
    racket_at_hit: [f64; 3],
    hit: bool,
    landing: Option<[f64; 3]>,
    cost: f64,
}

/// Why rallyd let a ball go (`EpisodeReport::reason`), by name.
pub fn reason_name(reason: u32) -> &'static str {
    ["committed", "out of reach", "tracker lost", "commit failed"]
        .get(reason as usize)
        .copied()
        .unwrap_or("unknown")
}

impl From<&EpisodeReport> for Episode {
    fn from(r: &EpisodeReport) -> Self {
        Self {
            sequence: r.sequence,
            t: to_seconds(r.timestamp_ns),
            committed: r.committed == 1,
            reason: reason_name(r.reason),
            policy_version: r.policy_version,
            context: r.context,
            theta: r.theta,
            rho: r.rho,
            predicted_t: to_seconds(r.predicted_time_ns),
            predicted_p: r.predicted_position,
            ball_at_hit: r.ball_at_hit,
            racket_at_hit: r.racket_at_hit,
            hit: r.hit == 1,
            landing: (r.has_landing == 1).then_some(r.landing),
            cost: r.cost,
        }
    }
}

/// Prints rallyd's episode reports as JSON lines as they come.
pub fn episodes(args: &EpisodesArgs) -> Result<(), Failure> {
    let node = node("rally-episodes")?;
    let subscriber = subscriber::<EpisodeReport>(&node, services::EPISODES, 16)?;
    let mut out = std::io::stdout().lock();
    let mut seen = 0;
    let _ = poll(Duration::from_secs_f64(args.timeout.max(0.0)), || {
        while let Some(r) = subscriber
            .receive()
            .map_err(|e| ipc_failure("episodes")(&e))?
        {
            let episode = Episode::from(&*r);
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
    Ok(())
}
