//! `rally-view` (run as `rally view`): the running stack in 3-D, in Rerun. A subscriber
//! like any other — joint states and commands, observations, telemetry, episode reports,
//! the sim's ball truth and events — so it adds nothing to rallyd's tick; it logs them to
//! a Rerun viewer it spawns, to one at an address, or to an `.rrd` file to open later
//! with `rerun FILE.rrd`.

mod arm;
mod court;
mod layout;
mod rerun;
mod view;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::Parser;
use rally_core::scene::SimConfig;
use rally_ipc::Subscriber;
use rally_ipc::open_node;
use rally_ipc::services;
use rally_program::entry;
use rally_program::failure::Failure;

use arm::ArmModel;
use view::View;

fn main() -> ExitCode {
    entry::main(|args: Args| run(&args))
}

/// The running stack in Rerun: the arm and its commanded ghost, the ball's truth, the
/// tracker's points and the EKF, each commit's predicted crossing with its covariance and
/// planned racket, the court, the target, landings, and rallyd's latency and faults.
#[derive(Debug, Parser)]
#[command(name = "rally-view", bin_name = "rally view", version)]
struct Args {
    /// Write the recording to this .rrd file (open it with `rerun FILE.rrd`).
    #[arg(long, conflicts_with_all = ["connect", "spawn"])]
    save: Option<PathBuf>,
    /// Stream to a Rerun viewer at this gRPC address [e.g. rerun+http://127.0.0.1:9876/proxy].
    #[arg(long, conflicts_with = "spawn")]
    connect: Option<String>,
    /// Start a Rerun viewer (the `rerun` program on the PATH) and stream to it [the
    /// default without --save or --connect].
    #[arg(long)]
    spawn: bool,
    /// The scene: the court and the arm's mount.
    #[arg(long, default_value = "config/sim.toml")]
    sim_config: PathBuf,
    #[arg(long, default_value = "config/wam7.urdf")]
    urdf: PathBuf,
    /// The estimator config rallyd runs with [default: rallyd's built-in].
    #[arg(long)]
    estimator: Option<PathBuf>,
    /// Stop after this many seconds [default: at SIGINT or SIGTERM].
    #[arg(long)]
    seconds: Option<f64>,
    /// Show a recording of rallyd's (`rallyd --record`) instead of the running stack:
    /// the joint states and observations it took, and the commands and episode reports
    /// of its replay (`rallyd --replay`); no ball truth or telemetry.
    #[arg(long, conflicts_with = "seconds")]
    replay: Option<PathBuf>,
}

/// The stack's services the view reads.
struct Ports {
    states: Subscriber<rally_ipc::messages::JointState>,
    commands: Subscriber<rally_ipc::messages::JointCommand>,
    truth: Subscriber<rally_ipc::messages::BallTruth>,
    observations: Subscriber<rally_ipc::messages::BallObservation>,
    telemetry: Subscriber<rally_ipc::messages::Telemetry>,
    episodes: Subscriber<rally_ipc::messages::EpisodeReport>,
    events: Subscriber<rally_ipc::messages::SimEvent>,
}

/// Drains `$port` into `$view.$log`.
macro_rules! drain {
    ($ports:ident . $port:ident => $view:ident . $log:ident) => {
        while let Some(sample) = $ports
            .$port
            .receive()
            .map_err(|e| anyhow::Error::new(e).context(concat!("receiving ", stringify!($port))))?
        {
            $view.$log(&sample)?;
        }
    };
}

fn run(args: &Args) -> Result<(), Failure> {
    let scene = SimConfig::from_toml(&rally_program::config::read(&args.sim_config)?)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", args.sim_config.display())))?;
    let urdf = rally_program::config::read(&args.urdf)?;
    let model = ArmModel::from_urdf(&urdf, scene.arm.mount).map_err(Failure::BadInput)?;
    let estimator = rally_program::config::estimator_config(args.estimator.as_deref())?;
    let rec = recording(args).map_err(Failure::Failed)?;
    if let Some(path) = &args.replay {
        let mut view = View::new(rec, model, estimator);
        court::log(view.recording(), &scene.court).map_err(Failure::Failed)?;
        view.log_shapes().map_err(Failure::Failed)?;
        return replay(&mut view, path);
    }

    let node = open_node("rally-view")?;
    let ports = Ports {
        states: services::JOINT_STATE.subscriber(&node)?,
        commands: services::JOINT_COMMAND.subscriber(&node)?,
        truth: services::BALL_TRUTH.subscriber(&node)?,
        observations: services::OBSERVATIONS.subscriber(&node)?,
        telemetry: services::TELEMETRY.subscriber(&node)?,
        episodes: services::EPISODES.subscriber(&node)?,
        events: services::SIM_EVENTS.subscriber(&node)?,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| Failure::Failed(anyhow!("the signal handler: {e}")))?;

    let mut view = View::new(rec, model, estimator);
    court::log(view.recording(), &scene.court).map_err(Failure::Failed)?;
    view.log_shapes().map_err(Failure::Failed)?;
    let started = Instant::now();
    let until = args.seconds.map(Duration::from_secs_f64);
    let drained = (|| -> anyhow::Result<()> {
        while !stop.load(Ordering::SeqCst) && until.is_none_or(|u| started.elapsed() < u) {
            // The 500 Hz streams first: their buffers are the ones a slow pass overflows.
            drain!(ports.truth => view.truth);
            drain!(ports.states => view.state);
            drain!(ports.commands => view.command);
            drain!(ports.observations => view.observation);
            drain!(ports.events => view.event);
            drain!(ports.telemetry => view.telemetry);
            drain!(ports.episodes => view.episode);
            // Every buffer holds more than 100 ms of its stream (docs/backend-contract.md):
            // waking every 10 ms loses nothing and keeps the view off the CPU rallyd needs.
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    })();
    finish(&view)?;
    drained.map_err(Failure::Failed)
}

/// Draws rallyd's recording at `path` as its replay goes.
fn replay(view: &mut View, path: &std::path::Path) -> Result<(), Failure> {
    let mut failed = None;
    let mut draw = |tick: rallyd::record::ReplayedTick| -> anyhow::Result<()> {
        for s in tick.states {
            view.state(&s.message)?;
        }
        for o in tick.observations {
            view.observation(&o.message)?;
        }
        if let Some(c) = tick.command {
            view.command(c)?;
        }
        tick.episodes.iter().try_for_each(|r| view.episode(r))
    };
    let replayed = rallyd::record::replay_with(path, |tick| {
        if failed.is_none() {
            failed = draw(tick).err();
        }
    })
    // The error's own line names its cause; as a chain it would say it twice.
    .map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    rally_program::errln!(
        "rally-view: replayed {} ticks of {}",
        replayed.ticks,
        path.display()
    );
    finish(view)?;
    failed.map_or(Ok(()), |e| Err(Failure::Failed(e)))
}

/// Says what was logged and writes the rest of it out.
fn finish(view: &View) -> Result<(), Failure> {
    let logged = &view.logged;
    rally_program::errln!(
        "rally-view: {} ball-truth samples, {} observations, {} arm poses, {} episodes, {} commits",
        logged.truth,
        logged.observations,
        logged.states,
        logged.episodes,
        logged.commits
    );
    view.recording()
        .flush_blocking()
        .map_err(|e| Failure::Failed(anyhow!("writing the recording: {e}")))
}

fn recording(args: &Args) -> anyhow::Result<rerun::RecordingStream> {
    let builder = rerun::RecordingStreamBuilder::new("rally");
    let rec = if let Some(path) = &args.save {
        builder
            .save(path)
            .with_context(|| format!("creating {}", path.display()))?
    } else if let Some(address) = &args.connect {
        builder
            .connect_grpc_opts(address.clone())
            .with_context(|| format!("connecting to the viewer at {address}"))?
    } else {
        builder.spawn().context("starting the `rerun` viewer")?
    };
    // Metres, z up: the world frame of config/sim.toml.
    rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    layout::send(&rec)?;
    Ok(rec)
}
