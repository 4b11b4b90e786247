//! `rally-tracker` (run as `rally tracker`): the tracker feed. From the sim it samples
//! the ball's true state at the camera rate on the sim clock and publishes it through the
//! noise model; from a recorded CSV it replays the rows on their own timestamps.
//! `--record` writes what it publishes, in the form replay reads. From OptiTrack Motive
//! it takes NatNet frames (natnet.rs).

mod natnet;

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use nalgebra::Vector3;
use rally_core::scene::{WorldConfig, WorldFile};
use rally_core::tracking::TrackerNoise;
use rally_ipc::messages::{BallObservation, BallTruth};
use rally_ipc::{services, to_ns, to_seconds};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use std::process::ExitCode;

use clap::Parser;
use rally_program::entry;

use rally_ipc::{Node, ipc_failure, open_node};
use rally_program::failure::Failure;
use rally_program::track_csv::read_track;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// The running sim's true ball state through the noise model.
    Sim,
    /// A recorded CSV (t,x,y,z).
    Replay,
    /// OptiTrack Motive's NatNet data stream (the --natnet-* options).
    Natnet,
}

fn main() -> ExitCode {
    entry::main(|args: Args| run(&args))
}

/// The tracker feed: the sim's ball through a noise model, a recording replayed, or
/// OptiTrack.
#[derive(Debug, Parser)]
#[command(name = "rally-tracker", bin_name = "rally tracker", version)]
pub struct Args {
    #[arg(long, value_enum)]
    source: Source,
    /// The recording to replay (with `--source replay`).
    file: Option<PathBuf>,
    /// Write every published observation to this CSV.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Camera rate, Hz.
    #[arg(long, default_value_t = 120.0)]
    rate: f64,
    /// Position noise per axis (1σ), m.
    #[arg(long, default_value_t = 0.003)]
    sigma: f64,
    /// Share of frames dropped.
    #[arg(long, default_value_t = 0.02)]
    dropout: f64,
    /// Share of frames that are outliers.
    #[arg(long, default_value_t = 0.0)]
    outlier: f64,
    /// How far an outlier jumps per axis (uniform ±), m.
    #[arg(long, default_value_t = 0.5)]
    outlier_jump: f64,
    /// Capture-to-publication delay, s.
    #[arg(long, default_value_t = 0.0)]
    latency: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this long (sim time for the sim, wall time for a replay or NatNet), s.
    #[arg(long)]
    duration: Option<f64>,
    /// A world unlike the model (config/worlds/): with the sim, its cameras' calibration
    /// error and unaccounted latency (`tracker_offset_m`, `tracker_delay_ms`).
    #[arg(long)]
    world: Option<PathBuf>,
    #[command(flatten)]
    natnet: crate::natnet::NatNetArgs,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let noise = noise(args)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| Failure::Failed(anyhow!("installing the signal handler: {e}")))?;
    let node = open_node("rally-tracker")?;
    let publisher = services::OBSERVATIONS.publisher(&node)?;
    let mut recorder = recorder(args.record.as_deref())?;
    let mut sequence = 0u64;
    let mut publish = |timestamp_ns: u64, p: &Vector3<f64>| -> Result<(), Failure> {
        sequence += 1;
        publisher
            .send_copy(BallObservation {
                sequence,
                timestamp_ns,
                position: [p.x, p.y, p.z],
            })
            .map_err(ipc_failure("publishing an observation"))?;
        if let Some(file) = recorder.as_mut() {
            // Nanosecond times and shortest round-trip positions: a replay reads back
            // exactly what was published.
            writeln!(
                file,
                "{:.9},{},{},{}",
                to_seconds(timestamp_ns),
                p.x,
                p.y,
                p.z
            )?;
        }
        Ok(())
    };
    let cameras =
        rally_program::read_parsed_or_default(args.world.as_deref(), WorldFile::from_toml)
            .map_err(|e| Failure::BadInput(e.into()))?
            .world;
    match args.source {
        Source::Sim => from_sim(&node, &noise, &cameras, args, &stop, &mut publish)?,
        Source::Natnet => {
            crate::natnet::run(&node, &args.natnet, args.duration, &stop, &mut publish)?
        }
        Source::Replay => replay(args, &stop, &mut publish)?,
    }
    if let Some(mut file) = recorder {
        file.flush()?;
    }
    Ok(())
}

/// The tracker's noise model from the command line, every value in range.
fn noise(args: &Args) -> Result<TrackerNoise, Failure> {
    let noise = TrackerNoise {
        rate: args.rate,
        sigma: args.sigma,
        dropout: args.dropout,
        outlier: args.outlier,
        outlier_jump: args.outlier_jump,
        latency: args.latency,
    };
    let checks = [
        ("--rate", noise.rate > 0.0 && noise.rate.is_finite()),
        ("--sigma", noise.sigma >= 0.0 && noise.sigma.is_finite()),
        ("--dropout", (0.0..=1.0).contains(&noise.dropout)),
        ("--outlier", (0.0..=1.0).contains(&noise.outlier)),
        (
            "--outlier-jump",
            noise.outlier_jump >= 0.0 && noise.outlier_jump.is_finite(),
        ),
        (
            "--latency",
            noise.latency >= 0.0 && noise.latency.is_finite(),
        ),
    ];
    if let Some((name, _)) = checks.iter().find(|(_, ok)| !ok) {
        return Err(Failure::BadInput(anyhow!("{name} is out of range")));
    }
    Ok(noise)
}

/// The track file `--record` names, its header written.
fn recorder(path: Option<&Path>) -> Result<Option<BufWriter<File>>, Failure> {
    let Some(path) = path else {
        return Ok(None);
    };
    let mut file =
        BufWriter::new(File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(file, "t,x,y,z")?;
    Ok(Some(file))
}

/// `--source replay`: the recorded track published on its own timing.
fn replay(args: &Args, stop: &AtomicBool, publish: &mut Publish) -> Result<(), Failure> {
    let path = args
        .file
        .as_ref()
        .ok_or_else(|| Failure::BadInput(anyhow!("--source replay needs the FILE to replay")))?;
    let track = read_track(path).map_err(|e| Failure::BadInput(e.into()))?;
    let start = Instant::now();
    let first = track.first().map_or(0.0, |o| o.t);
    for observation in &track {
        if stop.load(Ordering::SeqCst) || args.duration.is_some_and(|d| observation.t - first > d) {
            break;
        }
        let due = start + Duration::from_secs_f64(observation.t - first);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        publish(to_ns(observation.t), &observation.position)?;
    }
    Ok(())
}

/// Publishes (and records) one observation: capture time, position.
pub type Publish<'a> = dyn FnMut(u64, &Vector3<f64>) -> Result<(), Failure> + 'a;

/// Samples the sim's ball truth at the camera rate on the sim clock (between two truths
/// the ball moves along their chord, 2 ms apart), through the noise model — seen by
/// cameras registered `world.tracker_offset_m` off and stamped `tracker_delay_ms` early
/// in a world unlike the model — published `latency` later on the sim clock.
fn from_sim(
    node: &Node,
    noise: &TrackerNoise,
    world: &WorldConfig,
    args: &Args,
    stop: &AtomicBool,
    publish: &mut Publish,
) -> Result<(), Failure> {
    let truths = services::BALL_TRUTH.subscriber(node)?;
    let mut rng = SmallRng::seed_from_u64(args.seed);
    let period = 1.0 / noise.rate;
    let mut previous: Option<BallTruth> = None;
    let mut next_frame = 0.0;
    let mut pending: VecDeque<(f64, u64, Vector3<f64>)> = VecDeque::new();
    let mut started: Option<f64> = None;
    let (offset, early) = (
        Vector3::from(world.tracker_offset_m),
        world.tracker_delay_ms * 1e-3,
    );
    while !stop.load(Ordering::SeqCst) {
        let Some(truth) = truths
            .receive()
            .map_err(ipc_failure("receiving the ball truth"))?
        else {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        let truth = *truth;
        let now = to_seconds(truth.timestamp_ns);
        let first = *started.get_or_insert(now);
        if args.duration.is_some_and(|d| now - first > d) {
            break;
        }
        match previous {
            Some(before) if before.launch_id == truth.launch_id && truth.launch_id != 0 => {
                let t0 = to_seconds(before.timestamp_ns);
                let (p0, p1) = (
                    Vector3::from(before.position),
                    Vector3::from(truth.position),
                );
                while next_frame <= now && now > t0 {
                    let s = (next_frame - t0) / (now - t0);
                    let at = p0 + (p1 - p0) * s + offset;
                    if let Some(seen) = noise.observe(&at, &mut rng) {
                        let stamp = to_ns(next_frame - early);
                        pending.push_back((next_frame + noise.latency, stamp, seen));
                    }
                    next_frame += period;
                }
            }
            _ if truth.launch_id != 0 => {
                // A new ball: the camera's next frame on its grid.
                next_frame = (now / period).ceil() * period;
            }
            _ => {}
        }
        while pending
            .front()
            .is_some_and(|(release, _, _)| *release <= now + 1e-12)
        {
            if let Some((_, stamp, p)) = pending.pop_front() {
                publish(stamp, &p)?;
            }
        }
        previous = Some(truth);
    }
    Ok(())
}
