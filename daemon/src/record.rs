//! Record and replay, for debugging a miss (issue 9, item 6). `rallyd --record FILE`
//! writes everything the controller depends on: a set-up line (config, URDF, ProMP,
//! estimator, the starting policy — the seed of its sampling is in the config), every
//! policy it swapped in, and per tick what it read (the time, the joint state, its
//! staleness, the observations drained, the τ_des in force) and what it wrote (the command, an episode
//! report). `rallyd --replay FILE` rebuilds the controller from the set-up, feeds it
//! the ticks, and checks every command and report against the recording: the same
//! binary reproduces a run bit for bit, and a changed one shows where it departs.
//!
//! The control thread never writes: it pushes a fixed-size [`TickRecord`] into a
//! wait-free ring (rtrb, allocated at start), and a writer thread turns the ring into
//! JSON lines. A ring that is full (the disk is slower than 500 Hz) drops the tick and
//! counts it; the replay then stops at the gap and says so.

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use rally_core::estimation::EstimatorConfig;
use rally_core::ipc::messages::{BallObservation, EpisodeReport, JointCommand, JointState};
use rally_core::movement::ProMp;
use rally_core::policy::GaussianPolicy;
use serde::{Deserialize, Serialize};

use crate::config::RallydConfig;
use crate::controller::Controller;

/// Observations drained per tick at most (120 Hz: one or two per 2 ms).
pub const OBSERVATION_CAPACITY: usize = 64;
/// Ticks the ring holds: 8 s at 500 Hz.
const RING_TICKS: usize = 4096;

/// One tick, as the control thread hands it over: fixed size, no heap.
#[derive(Clone, Copy, Debug)]
pub struct TickRecord {
    pub tick: u64,
    pub now: f64,
    pub stale: bool,
    pub state: JointState,
    pub observation_count: usize,
    pub observations: [BallObservation; OBSERVATION_CAPACITY],
    /// The policy in use for this tick (after a swap before it).
    pub policy_version: u64,
    /// τ_des for the next commit (after a change before it).
    pub target: [f64; 2],
    pub command: JointCommand,
    pub episode: Option<EpisodeReport>,
}

/// What a replay needs to rebuild the controller.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Setup {
    pub config: RallydConfig,
    pub urdf: String,
    pub promp: ProMp,
    pub estimator: EstimatorConfig,
    pub policy: GaussianPolicy,
}

/// One line of a recording.
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
enum Line {
    Setup(Box<Setup>),
    Policy {
        version: u64,
        policy: GaussianPolicy,
    },
    Tick(Box<TickLine>),
    /// Ticks the ring dropped before the next one.
    Gap {
        dropped: u64,
    },
}

/// One tick as written: what the controller read and what it wrote.
#[derive(Debug, Serialize, Deserialize)]
struct TickLine {
    tick: u64,
    now: f64,
    stale: bool,
    state: JointState,
    observations: Vec<BallObservation>,
    policy_version: u64,
    target: [f64; 2],
    command: JointCommand,
    episode: Option<EpisodeReport>,
}

/// The control thread's end: push a tick, never block.
pub struct Recorder {
    ring: rtrb::Producer<TickRecord>,
    dropped: u64,
}

impl Recorder {
    /// Starts the writer on `path`. Accepted policies arrive on `policies` (from the
    /// policy thread, which may allocate) before any tick uses them.
    pub fn start(
        path: &Path,
        setup: &Setup,
        policies: mpsc::Receiver<(u64, GaussianPolicy)>,
    ) -> anyhow::Result<(Recorder, JoinHandle<anyhow::Result<()>>)> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("creating the recording {}", path.display()))?;
        let mut out = std::io::BufWriter::new(file);
        write_line(&mut out, &Line::Setup(Box::new(setup.clone())))?;
        let (ring, consumer) = rtrb::RingBuffer::new(RING_TICKS);
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(out, consumer, policies))?;
        Ok((Recorder { ring, dropped: 0 }, writer))
    }

    /// Hands a tick to the writer; a full ring drops it (counted, written as a gap).
    pub fn push(&mut self, record: &TickRecord) {
        if self.ring.push(*record).is_err() {
            self.dropped += 1;
        }
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

fn write_line(out: &mut impl Write, line: &Line) -> anyhow::Result<()> {
    serde_json::to_writer(&mut *out, line)?;
    out.write_all(b"\n")?;
    Ok(())
}

/// The writer thread: drains the ring into lines until the control thread's end is
/// dropped and the ring is empty. A tick whose policy is not written yet waits for it.
fn write_all(
    mut out: std::io::BufWriter<std::fs::File>,
    mut ring: rtrb::Consumer<TickRecord>,
    policies: mpsc::Receiver<(u64, GaussianPolicy)>,
) -> anyhow::Result<()> {
    let (mut written_version, mut last_tick) = (1u64, None::<u64>);
    loop {
        let Ok(record) = ring.pop() else {
            if ring.is_abandoned() {
                out.flush()?;
                return Ok(());
            }
            out.flush()?;
            std::thread::sleep(Duration::from_millis(5));
            continue;
        };
        while record.policy_version > written_version {
            let (version, policy) =
                policies.recv_timeout(Duration::from_secs(5)).map_err(|_| {
                    anyhow!(
                        "policy {} never reached the recorder",
                        record.policy_version
                    )
                })?;
            write_line(&mut out, &Line::Policy { version, policy })?;
            written_version = written_version.max(version);
        }
        if let Some(last) = last_tick
            && record.tick > last + 1
        {
            write_line(
                &mut out,
                &Line::Gap {
                    dropped: record.tick - last - 1,
                },
            )?;
        }
        last_tick = Some(record.tick);
        write_line(
            &mut out,
            &Line::Tick(Box::new(TickLine {
                tick: record.tick,
                now: record.now,
                stale: record.stale,
                state: record.state,
                observations: record.observations[..record.observation_count].to_vec(),
                policy_version: record.policy_version,
                target: record.target,
                command: record.command,
                episode: record.episode,
            })),
        )?;
    }
}

/// What a replay found.
#[derive(Debug, Default, Serialize)]
pub struct Replay {
    pub ticks: u64,
    /// The episode reports the replayed controller produced, in order.
    pub episodes: Vec<EpisodeReport>,
    /// The first tick whose command or report differs from the recording, and how.
    pub divergence: Option<String>,
    /// Set when the recording has a gap: the replay stops there.
    pub gap_at: Option<u64>,
}

/// Rebuilds the controller from `path`'s set-up and replays its ticks, comparing each
/// command (its publication time aside) and episode report with the recorded ones.
pub fn replay(path: &Path) -> anyhow::Result<Replay> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("opening the recording {}", path.display()))?;
    let mut lines = std::io::BufReader::new(file).lines().enumerate();
    let parse = |(number, line): (usize, std::io::Result<String>)| -> anyhow::Result<Line> {
        let line = line?;
        serde_json::from_str(&line).with_context(|| {
            format!(
                "{}: line {} is not a recording line",
                path.display(),
                number + 1
            )
        })
    };
    let Some(first) = lines.next() else {
        bail!("{}: empty recording", path.display());
    };
    let Line::Setup(setup) = parse(first)? else {
        bail!("{}: the first line is not the set-up", path.display());
    };
    let mut controller = Controller::new(
        setup.config.clone(),
        &setup.urdf,
        &setup.promp,
        setup.policy.clone(),
        &setup.estimator,
    )?;
    let mut policies: HashMap<u64, GaussianPolicy> = HashMap::new();
    let mut result = Replay::default();
    for line in lines {
        match parse(line)? {
            Line::Setup(_) => bail!("{}: a second set-up line", path.display()),
            Line::Policy { version, policy } => {
                policies.insert(version, policy);
            }
            Line::Gap { .. } => {
                result.gap_at = Some(result.ticks);
                break;
            }
            Line::Tick(line) => {
                let TickLine {
                    tick,
                    now,
                    stale,
                    state,
                    observations,
                    policy_version,
                    target,
                    command,
                    episode,
                } = *line;
                if policy_version != controller.policy_version {
                    let policy = policies.remove(&policy_version).ok_or_else(|| {
                        anyhow!("tick {tick}: policy {policy_version} is not in the recording")
                    })?;
                    controller
                        .set_policy(policy, policy_version)
                        .map_err(|e| anyhow!("tick {tick}: policy {policy_version}: {e}"))?;
                }
                if target != controller.target() {
                    controller.set_target(target);
                }
                let replayed = JointCommand {
                    published_ns: command.published_ns,
                    ..*controller.tick(now, &state, stale, &observations)
                };
                let report = controller.finished.take();
                result.ticks += 1;
                if let Some(report) = report {
                    result.episodes.push(report);
                }
                if result.divergence.is_none() {
                    if replayed != command {
                        result.divergence = Some(format!(
                            "tick {tick}: the command differs: recorded {command:?}, replayed {replayed:?}"
                        ));
                    } else if report != episode {
                        result.divergence = Some(format!(
                            "tick {tick}: the episode report differs: recorded {episode:?}, replayed {report:?}"
                        ));
                    }
                }
            }
        }
    }
    Ok(result)
}
