//! `rally-sim`: the simulated WAM backend process. Subscribes to joint commands;
//! publishes joint states, the ball's truth, the sim clock and ball events every control
//! period; serves launch requests. Real time (paced by the wall clock) or lockstep (one
//! control period per joint command, as fast as commands come).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use rally_core::scene::SimConfig;
use rally_ipc::iceoryx2::port::update_connections::UpdateConnections;
use rally_ipc::messages::{SimClock, SimEvent};
use rally_ipc::{open_node, services};
use rally_sim::backend::Backend;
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

/// A line on stderr that never panics (a closed stderr makes `eprintln!` panic).
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

fn main() -> std::process::ExitCode {
    match run(&Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            note!("rally-sim: {e:#}");
            // A config or robot it cannot use is bad input (2), as for every rally command.
            let refused = e.downcast_ref::<Refused>().is_some();
            std::process::ExitCode::from(if refused { 2 } else { 1 })
        }
    }
}

/// A start refused for what it was given.
#[derive(Debug, thiserror::Error)]
#[error("{0:#}")]
struct Refused(anyhow::Error);

fn run(args: &Args) -> anyhow::Result<()> {
    let refused = |e: anyhow::Error| Refused(e);
    let config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))
                .map_err(refused)?;
            SimConfig::from_toml(&text)
                .with_context(|| path.display().to_string())
                .map_err(refused)?
        }
        None => SimConfig::default(),
    };
    let urdf = std::fs::read_to_string(&args.urdf)
        .with_context(|| format!("reading {}", args.urdf.display()))
        .map_err(refused)?;
    let period = Duration::from_secs_f64(config.physics.control_period);
    let world = World::new(&urdf, config, args.seed)
        .context("building the world")
        .map_err(refused)?;
    let mut backend = Backend::new(world);

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;

    let node = open_node("rally-sim")?;
    let commands = services::JOINT_COMMAND.subscriber(&node)?;
    let states = services::JOINT_STATE.publisher(&node)?;
    let balls = services::BALL_TRUTH.publisher(&node)?;
    let clock = services::SIM_CLOCK.publisher(&node)?;
    let events = services::SIM_EVENTS.publisher(&node)?;
    let launches = services::LAUNCH.server(&node)?;

    let mut pending_events = Vec::with_capacity(16);
    let publish = |backend: &mut Backend, pending: &mut Vec<SimEvent>| -> anyhow::Result<()> {
        let state = backend.joint_state();
        states
            .send_copy(state)
            .context("publishing a joint state")?;
        balls
            .send_copy(backend.ball_truth())
            .context("publishing the ball truth")?;
        clock
            .send_copy(SimClock {
                sequence: state.sequence,
                timestamp_ns: state.timestamp_ns,
            })
            .context("publishing the sim clock")?;
        pending.clear();
        backend.events(pending);
        for event in pending.iter() {
            events.send_copy(*event).context("publishing an event")?;
        }
        Ok(())
    };
    publish(&mut backend, &mut pending_events)?;
    note!(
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
        while let Some(request) = launches.receive().context("receiving a launch request")? {
            let response = backend.launch(&request);
            request.send_copy(response).context("answering a launch")?;
        }
        if args.lockstep {
            // Each command, accepted or rejected (and counted), is one period.
            let Some(command) = commands.receive().context("receiving a command")? else {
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
            while let Some(command) = commands.receive().context("receiving a command")? {
                let _ = backend.accept(&command);
            }
        }
        backend.step();
        publish(&mut backend, &mut pending_events)?;
    }
    note!("rally-sim: stopped at t = {:.3} s", backend.world.time());
    Ok(())
}
