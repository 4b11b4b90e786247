//! Record and replay, for debugging a miss. `rallyd --record FILE` writes everything the
//! step depends on: a set-up line (config — with the seed of θ's sampling —, URDF,
//! ProMP, estimator, the starting policy, the pacing mode), every policy pushed, and per
//! tick what came in (the wall time, the joint states and observations as received
//! with their publishers, a policy or target handed over, failed sends) and what went
//! out (the command, the episode reports). `rallyd --replay FILE` rebuilds the step from
//! the set-up, feeds it the ticks, and checks every command and report against the
//! recording: the same binary reproduces a run bit for bit, and a changed one shows
//! where it departs.
//!
//! The control thread never writes: it pushes a fixed-size [`TickRecord`] into a
//! wait-free ring (rtrb, allocated at start), and a writer thread turns the ring into
//! JSON lines. A ring that is full (the disk is slower than 500 Hz) drops the tick and
//! counts it; the replay then stops at the gap and says so.

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use rally_core::estimation::EstimatorConfig;
use rally_core::movement::ProMp;
use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::{BallObservation, EpisodeReport, JointCommand, JointState};
use serde::{Deserialize, Serialize};

use crate::config::RallydConfig;
use crate::controller::{Controller, StartError};
use crate::inputs::Received;
use crate::motion::{self, Motion};
use crate::safety::Limits;
use crate::step::{Finished, Input, Mode, OBSERVATION_CAPACITY, STATE_CAPACITY, Step};

/// Ticks the ring holds: 8 s at 500 Hz.
const RING_TICKS: usize = 4096;

/// Why a recording could not be written or replayed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the recording: {0}")]
    Write(#[from] std::io::Error),
    #[error("writing the recording: {0}")]
    Encode(#[from] serde_json::Error),
    #[error("policy {0} never reached the recorder")]
    PolicyLost(u64),
    #[error("{}: line {line} is not a recording line: {source}", path.display())]
    Line {
        path: PathBuf,
        line: usize,
        source: serde_json::Error,
    },
    #[error("{}: {what}", path.display())]
    Malformed { path: PathBuf, what: &'static str },
    #[error("tick {tick}: policy {version} is not in the recording")]
    MissingPolicy { tick: u64, version: u64 },
    #[error("the recorded set-up: {0}")]
    Setup(#[from] StartError),
    #[error("the recorded robot: {0}")]
    Robot(#[from] rally_core::robot::ModelError),
}

/// One tick, as the control thread hands it over: fixed size, no heap.
#[derive(Clone, Copy, Debug)]
pub struct TickRecord {
    pub tick: u64,
    pub wall_ns: u64,
    pub state_count: usize,
    pub states: [Received<JointState>; STATE_CAPACITY],
    pub observation_count: usize,
    pub observations: [Received<BallObservation>; OBSERVATION_CAPACITY],
    /// The version of a policy handed to the step this tick.
    pub policy: Option<u64>,
    pub target: Option<[f64; 2]>,
    pub ipc_errors: u32,
    pub command: Option<JointCommand>,
    pub episodes: Finished,
}

/// What a replay needs to rebuild the step.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    pub config: RallydConfig,
    pub urdf: String,
    pub promp: ProMp,
    pub estimator: EstimatorConfig,
    pub policy: GaussianPolicy,
    pub mode: Mode,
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

/// One tick as written: what the step read and what it wrote.
#[derive(Debug, Serialize, Deserialize)]
struct TickLine {
    tick: u64,
    wall_ns: u64,
    states: Vec<Received<JointState>>,
    observations: Vec<Received<BallObservation>>,
    policy: Option<u64>,
    target: Option<[f64; 2]>,
    ipc_errors: u32,
    command: Option<JointCommand>,
    episodes: Vec<EpisodeReport>,
}

/// The control thread's end: push a tick, never block.
pub struct Recorder {
    ring: rtrb::Producer<TickRecord>,
    dropped: u64,
}

impl Recorder {
    /// Starts the writer on `path`. Accepted policies arrive on `policies` (from the
    /// request thread, which may allocate) before any tick uses them.
    pub fn start(
        path: &Path,
        setup: &Setup,
        policies: mpsc::Receiver<(u64, GaussianPolicy)>,
    ) -> Result<(Recorder, JoinHandle<Result<(), RecordError>>), RecordError> {
        let file = std::fs::File::create(path).map_err(|source| RecordError::File {
            path: path.to_owned(),
            source,
        })?;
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

fn write_line(out: &mut impl Write, line: &Line) -> Result<(), RecordError> {
    serde_json::to_writer(&mut *out, line)?;
    out.write_all(b"\n")?;
    Ok(())
}

/// The writer thread: drains the ring into lines until the control thread's end is
/// dropped and the ring is empty. A tick that hands over a policy not written yet waits
/// for it.
fn write_all(
    mut out: std::io::BufWriter<std::fs::File>,
    mut ring: rtrb::Consumer<TickRecord>,
    policies: mpsc::Receiver<(u64, GaussianPolicy)>,
) -> Result<(), RecordError> {
    let (mut written_version, mut last_tick) = (1u64, None::<u64>);
    loop {
        let Ok(record) = ring.pop() else {
            out.flush()?;
            if ring.is_abandoned() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(5));
            continue;
        };
        while let Some(version) = record.policy.filter(|v| *v > written_version) {
            let (got, policy) = policies
                .recv_timeout(Duration::from_secs(5))
                .map_err(|_| RecordError::PolicyLost(version))?;
            write_line(
                &mut out,
                &Line::Policy {
                    version: got,
                    policy,
                },
            )?;
            written_version = written_version.max(got);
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
                wall_ns: record.wall_ns,
                states: record.states[..record.state_count].to_vec(),
                observations: record.observations[..record.observation_count].to_vec(),
                policy: record.policy,
                target: record.target,
                ipc_errors: record.ipc_errors,
                command: record.command,
                episodes: record.episodes.as_slice().to_vec(),
            })),
        )?;
    }
}

/// What a replay found.
#[derive(Debug, Default, Serialize)]
pub struct Replay {
    pub ticks: u64,
    /// The episode reports the replayed step produced, in order.
    pub episodes: Vec<EpisodeReport>,
    /// The first tick whose command or reports differ from the recording, and how.
    pub divergence: Option<String>,
    /// Set when the recording has a gap: the replay stops there.
    pub gap_at: Option<u64>,
    /// The recorded command stream, as a backend sees it.
    pub motion: Motion,
}

/// One tick of a replay, as the replayed step saw and answered it: what a view of the
/// recording draws.
#[derive(Clone, Copy, Debug)]
pub struct ReplayedTick<'a> {
    pub states: &'a [Received<JointState>],
    pub observations: &'a [Received<BallObservation>],
    pub command: Option<&'a JointCommand>,
    pub episodes: &'a [EpisodeReport],
}

/// One recorded tick through `step`, shown to `on_tick`; the first command or episode
/// report that differs from the recorded one is `result`'s divergence.
fn replay_tick(
    step: &mut Step,
    line: &TickLine,
    policy: Option<(u64, GaussianPolicy)>,
    result: &mut Replay,
    on_tick: &mut impl FnMut(ReplayedTick),
) {
    let output = step.step(Input {
        wall_ns: line.wall_ns,
        states: &line.states,
        observations: &line.observations,
        policy,
        target: line.target,
        ipc_errors: line.ipc_errors,
    });
    let reports = output.episodes.as_slice();
    result.ticks += 1;
    result.episodes.extend_from_slice(reports);
    on_tick(ReplayedTick {
        states: &line.states,
        observations: &line.observations,
        command: output.command.as_ref(),
        episodes: reports,
    });
    if result.divergence.is_some() {
        return;
    }
    let (recorded, replayed) = (comparable(line.command), comparable(output.command));
    if recorded != replayed {
        result.divergence = Some(format!(
            "tick {}: the command differs: recorded {recorded:?}, replayed {replayed:?}",
            line.tick
        ));
    } else if reports.len() != line.episodes.len()
        || reports
            .iter()
            .zip(&line.episodes)
            .any(|(a, b)| !a.same_as(b))
    {
        result.divergence = Some(format!(
            "tick {}: the episode reports differ: recorded {:?}, replayed {reports:?}",
            line.tick, line.episodes
        ));
    }
}

/// A command as compared: its publication time is the wall clock's, not the step's.
fn comparable(command: Option<JointCommand>) -> Option<JointCommand> {
    command.map(|c| JointCommand {
        published_ns: 0,
        ..c
    })
}

/// Rebuilds the step from `path`'s set-up and replays its ticks through it, comparing
/// each command and episode report with the recorded ones.
pub fn replay(path: &Path) -> Result<Replay, RecordError> {
    replay_with(path, |_| {})
}

/// [`replay`], showing every replayed tick to `on_tick` as it goes.
pub fn replay_with(
    path: &Path,
    mut on_tick: impl FnMut(ReplayedTick),
) -> Result<Replay, RecordError> {
    let file = |source| RecordError::File {
        path: path.to_owned(),
        source,
    };
    let malformed = |what| RecordError::Malformed {
        path: path.to_owned(),
        what,
    };
    let opened = std::fs::File::open(path).map_err(file)?;
    let mut lines = std::io::BufReader::new(opened).lines().enumerate();
    let parse = |(number, line): (usize, std::io::Result<String>)| -> Result<Line, RecordError> {
        let line = line.map_err(file)?;
        serde_json::from_str(&line).map_err(|source| RecordError::Line {
            path: path.to_owned(),
            line: number + 1,
            source,
        })
    };
    let Some(first) = lines.next() else {
        return Err(malformed("empty recording"));
    };
    let Line::Setup(setup) = parse(first)? else {
        return Err(malformed("the first line is not the set-up"));
    };
    let controller = Controller::new(
        setup.config.clone(),
        &setup.urdf,
        &setup.promp,
        setup.policy.clone(),
        &setup.estimator,
    )?;
    let mut step = Step::new(controller, setup.mode);
    let mut policies: HashMap<u64, GaussianPolicy> = HashMap::new();
    let mut result = Replay::default();
    let mut commands = Vec::new();
    for line in lines {
        match parse(line)? {
            Line::Setup(_) => return Err(malformed("a second set-up line")),
            Line::Policy { version, policy } => {
                policies.insert(version, policy);
            }
            Line::Gap { .. } => {
                result.gap_at = Some(result.ticks);
                break;
            }
            Line::Tick(line) => {
                let policy = match line.policy {
                    Some(version) => Some((
                        version,
                        policies
                            .remove(&version)
                            .ok_or(RecordError::MissingPolicy {
                                tick: line.tick,
                                version,
                            })?,
                    )),
                    None => None,
                };
                replay_tick(&mut step, &line, policy, &mut result, &mut on_tick);
                if let Some(command) = line.command {
                    commands.push((command, line.states.last().map(|s| s.message)));
                }
            }
        }
    }
    let arm = rally_core::robot::Arm::from_urdf(&setup.urdf, rally_core::robot::RACKET_HEAD)?;
    let c = &setup.config.control;
    let limits = Limits::of(&arm, c.limit_margin, &c.acceleration_limits, &c.jerk_limits);
    result.motion = motion::check(&commands, &limits, c.period);
    Ok(result)
}
