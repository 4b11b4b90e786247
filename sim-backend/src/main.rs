//! `rally-sim`: the simulated WAM backend process. Subscribes to joint commands;
//! publishes joint states, the ball's truth, the sim clock and ball events every control
//! period; serves launch requests. Real time (paced by the wall clock) or lockstep (one
//! control period per joint command, as fast as commands come).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::Parser;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use rally_core::ipc::messages::{
    BallTruth, JointCommand, JointState, LaunchRequest, LaunchResponse, SimClock, SimEvent,
};
use rally_core::ipc::{IpcError, open_node, pub_sub, services};
use rally_sim::backend::Backend;
use rally_sim::config::SimConfig;
use rally_sim::world::World;

#[derive(Debug, Parser)]
#[command(name = "rally-sim", version, about = "rally's simulated WAM backend")]
struct Args {
    /// Sim config (TOML); the defaults without it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The robot.
    #[arg(long, default_value = "config/wam7.urdf")]
    urdf: PathBuf,
    /// Paced by the wall clock (the default).
    #[arg(long, conflicts_with = "lockstep")]
    realtime: bool,
    /// One control period per joint command; the sim clock is the time to follow.
    #[arg(long)]
    lockstep: bool,
    /// Seed of the launcher's random throws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn main() -> std::process::ExitCode {
    match run(&Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rally-sim: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            SimConfig::from_toml(&text).with_context(|| path.display().to_string())?
        }
        None => SimConfig::default(),
    };
    let urdf = std::fs::read_to_string(&args.urdf)
        .with_context(|| format!("reading {}", args.urdf.display()))?;
    let period = Duration::from_secs_f64(config.physics.control_period);
    let world = World::new(&urdf, config, args.seed).map_err(|e| anyhow!("{e}"))?;
    let mut backend = Backend::new(world);

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;

    let node = open_node("rally-sim")?;
    let ipc = |e: IpcError| anyhow!(e);
    let commands = pub_sub::<JointCommand>(&node, services::JOINT_COMMAND, 0).map_err(ipc)?;
    let commands = commands
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let states = pub_sub::<JointState>(&node, services::JOINT_STATE, 1).map_err(ipc)?;
    let states = states
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let balls = pub_sub::<BallTruth>(&node, services::BALL_TRUTH, 1).map_err(ipc)?;
    let balls = balls
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let clock = pub_sub::<SimClock>(&node, services::SIM_CLOCK, 1).map_err(ipc)?;
    let clock = clock
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let events = pub_sub::<SimEvent>(&node, services::SIM_EVENTS, 16).map_err(ipc)?;
    let events = events
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let launch_name: ServiceName = services::LAUNCH.try_into().map_err(|e| anyhow!("{e:?}"))?;
    let launches = node
        .service_builder(&launch_name)
        .request_response::<LaunchRequest, LaunchResponse>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let launches = launches
        .server_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;

    let mut pending_events = Vec::with_capacity(16);
    let publish = |backend: &mut Backend, pending: &mut Vec<SimEvent>| -> anyhow::Result<()> {
        let state = backend.joint_state();
        states.send_copy(state).map_err(|e| anyhow!("{e:?}"))?;
        balls
            .send_copy(backend.ball_truth())
            .map_err(|e| anyhow!("{e:?}"))?;
        clock
            .send_copy(SimClock {
                sequence: state.sequence,
                timestamp_ns: state.timestamp_ns,
            })
            .map_err(|e| anyhow!("{e:?}"))?;
        pending.clear();
        backend.events(pending);
        for event in pending.iter() {
            events.send_copy(*event).map_err(|e| anyhow!("{e:?}"))?;
        }
        Ok(())
    };
    publish(&mut backend, &mut pending_events)?;
    eprintln!(
        "rally-sim: {} mode, control period {:?}",
        if args.lockstep {
            "lockstep"
        } else {
            "real-time"
        },
        period
    );
    let mut deadline = Instant::now() + period;
    let mut last_connect = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        while let Some(request) = launches.receive().map_err(|e| anyhow!("{e:?}"))? {
            let response = backend.launch(&request);
            request.send_copy(response).map_err(|e| anyhow!("{e:?}"))?;
        }
        if args.lockstep {
            // Each command, accepted or rejected (and counted), is one period.
            let Some(command) = commands.receive().map_err(|e| anyhow!("{e:?}"))? else {
                // Waiting for a command: hand the last state (history) to processes that
                // subscribed since, or they would wait for it forever.
                if last_connect.elapsed() > Duration::from_millis(5) {
                    let _ = states.update_connections();
                    let _ = balls.update_connections();
                    let _ = clock.update_connections();
                    last_connect = Instant::now();
                }
                std::thread::sleep(Duration::from_micros(20));
                continue;
            };
            let _ = backend.accept(&command);
        } else {
            let now = Instant::now();
            if now < deadline {
                std::thread::sleep(deadline - now);
            }
            deadline += period;
            // A late wake skips the periods it missed rather than running them back to back.
            let now = Instant::now();
            if now > deadline + period {
                deadline = now + period;
            }
            // The freshest command wins.
            while let Some(command) = commands.receive().map_err(|e| anyhow!("{e:?}"))? {
                let _ = backend.accept(&command);
            }
        }
        backend.step();
        publish(&mut backend, &mut pending_events)?;
    }
    eprintln!("rally-sim: stopped at t = {:.3} s", backend.world.time());
    Ok(())
}
