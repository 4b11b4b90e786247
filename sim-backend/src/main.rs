//! `rally-sim`: the simulated WAM backend process — the rapier3d world as an arm behind
//! the backend shell, which takes joint commands and publishes joint states; the world
//! also publishes the ball's truth, the sim clock and ball events every control period
//! and serves launch requests. Real time (paced by the wall clock) or lockstep (one
//! control period per joint command, as fast as commands come).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::Parser;
use rally_backend_shell::{Pacing, Shell};
use rally_core::scene::{SimConfig, WorldFile};
use rally_ipc::open_node;
use rally_sim::backend::{Backend, SimPorts};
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
    /// A world unlike the model (config/worlds/): how this simulated world departs from
    /// the scene the learner and rallyd believe. Without it: the model's world.
    #[arg(long)]
    world: Option<PathBuf>,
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
            let text = rally_program::read_text(path)
                .with_context(|| format!("reading {}", path.display()))
                .map_err(refused)?;
            SimConfig::from_toml(&text)
                .with_context(|| path.display().to_string())
                .map_err(refused)?
        }
        None => SimConfig::default(),
    };
    let urdf = rally_program::read_text(&args.urdf)
        .with_context(|| format!("reading {}", args.urdf.display()))
        .map_err(refused)?;
    let departures =
        rally_program::read_parsed_or_default(args.world.as_deref(), WorldFile::from_toml)
            .map_err(|e| refused(e.into()))?
            .world;
    let period = config.physics.control_period;
    let world = World::unlike_the_model(&urdf, config, departures, args.seed)
        .context("building the world")
        .map_err(refused)?;

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;

    let node = open_node("rally-sim")?;
    let mut backend = Backend::new(world, Some(SimPorts::open(&node)?));
    let contract = backend.contract();
    let mut shell = Shell::open(&node, contract, &mut backend)?;
    let pacing = if args.lockstep {
        Pacing::Lockstep
    } else {
        Pacing::RealTime
    };
    note!(
        "rally-sim: {} mode, control period {} ms",
        if args.lockstep {
            "lockstep"
        } else {
            "real-time"
        },
        period * 1e3
    );
    shell.run(&mut backend, pacing, &stop)?;
    note!(
        "rally-sim: stopped at t = {:.3} s ({} IPC errors of its own)",
        backend.world.time(),
        backend.ipc_errors
    );
    Ok(())
}
