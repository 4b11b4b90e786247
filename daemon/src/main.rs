//! `rallyd --config FILE [--lockstep | --clocked-by-backend] [--record FILE]`: the control
//! daemon process; `rallyd --replay FILE` replays a recording.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, anyhow};
use clap::Parser;
use hdrhistogram::Histogram;
use nalgebra::DVector;
use rally_core::estimation::EstimatorConfig;
use rally_core::ipc::messages::{
    BallObservation, EpisodeReport, JointCommand, JointState, Phase, Telemetry, to_ns, to_seconds,
};
use rally_core::ipc::{open_node, pub_sub, services};
use rally_core::movement::ProMp;
use rally_core::policy::GaussianPolicy;
use rallyd::clock::{monotonic_ns, setup_realtime, sleep_until};
use rallyd::config::RallydConfig;
use rallyd::controller::Controller;
use rallyd::record::{self, OBSERVATION_CAPACITY, Recorder, Setup, TickRecord};
use rallyd::requests::{Slot, serve};

#[derive(Debug, Parser)]
#[command(name = "rallyd", version, about = "rally's control daemon")]
struct Args {
    /// The config; the defaults (config/rallyd.toml) without it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Follow the sim clock: one tick per joint state.
    #[arg(long, conflicts_with = "clocked_by_backend")]
    lockstep: bool,
    /// Let a real-time backend clock the loop, as a robot clocks libfranka's: one tick
    /// per new joint state, with the real-time set-up and watchdog; no timer of its own.
    #[arg(long)]
    clocked_by_backend: bool,
    /// Record every tick's inputs and outputs to this file (JSON lines), for --replay.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Replay a recording through a fresh controller, print its episode reports (JSON
    /// lines) and check every command and report against the recorded ones: exit 0 when
    /// all match, 3 at the first that does not. Nothing else runs.
    #[arg(long, conflicts_with_all = ["config", "lockstep", "clocked_by_backend", "record"])]
    replay: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    if let Some(path) = &args.replay {
        return replay(path);
    }
    match run(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rallyd: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn replay(path: &std::path::Path) -> std::process::ExitCode {
    let result = match record::replay(path) {
        Ok(result) => result,
        Err(e) => {
            eprintln!("rallyd: {e:#}");
            return std::process::ExitCode::from(1);
        }
    };
    for episode in &result.episodes {
        if let Ok(line) = serde_json::to_string(episode) {
            println!("{line}");
        }
    }
    let gap = result.gap_at.map_or(String::new(), |t| {
        format!(" (stopped at a gap after tick {t})")
    });
    match &result.divergence {
        None => {
            eprintln!(
                "rallyd: replayed {} ticks and {} episodes{gap}: every command and report as recorded",
                result.ticks,
                result.episodes.len()
            );
            std::process::ExitCode::SUCCESS
        }
        Some(divergence) => {
            eprintln!("rallyd: the replay departs from the recording at {divergence}{gap}");
            std::process::ExitCode::from(3)
        }
    }
}

fn read(path: &PathBuf) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => {
            RallydConfig::from_toml(&read(path)?).with_context(|| path.display().to_string())?
        }
        None => RallydConfig::default(),
    };
    let urdf = read(&config.files.urdf)?;
    let promp: ProMp = serde_json::from_str(&read(&config.files.promp)?)
        .with_context(|| config.files.promp.display().to_string())?;
    let policy = match &config.files.policy {
        Some(path) => serde_json::from_str::<GaussianPolicy>(&read(path)?)
            .with_context(|| path.display().to_string())?,
        // The zero policy: θ = 0, the ProMP's own mean at the hit.
        None => GaussianPolicy::episodic(&DVector::zeros(14), &DVector::from_element(14, 0.5)),
    };
    let estimator = match &config.files.estimator {
        Some(path) => EstimatorConfig::from_toml_str(&read(path)?)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?,
        None => EstimatorConfig::rally(),
    };
    let period_ns = to_ns(config.control.period);
    // One tick per new state, the backend's clock followed.
    let per_state = args.lockstep || args.clocked_by_backend;
    let state_timeout_ns = to_ns(if args.lockstep {
        config.control.lockstep_state_timeout
    } else {
        config.control.state_timeout
    });
    let spin_ns = config.realtime.spin_us * 1000;
    let slot = Arc::new(Slot::default());
    let mut recorder = match &args.record {
        Some(path) => {
            let (accepted, policies) = std::sync::mpsc::channel();
            if let Ok(mut recorded) = slot.recorded.lock() {
                *recorded = Some(accepted);
            }
            let setup = Setup {
                config: config.clone(),
                urdf: urdf.clone(),
                promp: promp.clone(),
                estimator: estimator.clone(),
                policy: policy.clone(),
            };
            Some(Recorder::start(path, &setup, policies)?)
        }
        None => None,
    };
    let mut controller = Controller::new(config.clone(), &urdf, &promp, policy, &estimator)?;

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;
    let node = open_node("rallyd")?;
    let policy_thread = serve(slot.clone(), promp.dof(), controller.target(), stop.clone())?;
    let err = |e: &dyn std::fmt::Debug| anyhow!("{e:?}");
    let states = pub_sub::<JointState>(&node, services::JOINT_STATE, 1)?
        .subscriber_builder()
        .create()
        .map_err(|e| err(&e))?;
    let observations = pub_sub::<BallObservation>(&node, services::OBSERVATIONS, 0)?
        .subscriber_builder()
        .create()
        .map_err(|e| err(&e))?;
    let commands = pub_sub::<JointCommand>(&node, services::JOINT_COMMAND, 0)?
        .publisher_builder()
        .create()
        .map_err(|e| err(&e))?;
    let telemetry = pub_sub::<Telemetry>(&node, services::TELEMETRY, 1)?
        .publisher_builder()
        .create()
        .map_err(|e| err(&e))?;
    let episodes = pub_sub::<EpisodeReport>(&node, services::EPISODES, 16)?
        .publisher_builder()
        .create()
        .map_err(|e| err(&e))?;

    if !args.lockstep {
        let report = setup_realtime(
            config.realtime.fifo_priority,
            config.realtime.lock_memory,
            config.realtime.cpu,
        );
        for warning in &report.warnings {
            eprintln!("rallyd: warning: {warning}");
        }
    }
    eprintln!(
        "rallyd: {} mode, period {} µs",
        if args.lockstep {
            "lockstep"
        } else if args.clocked_by_backend {
            "real-time, clocked by the backend,"
        } else {
            "real-time"
        },
        period_ns / 1000
    );

    // Start-up allocations, all of them: the loop below allocates nothing.
    let mut jitter =
        Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3).map_err(|e| anyhow!("{e}"))?;
    let mut commit_time =
        Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3).map_err(|e| anyhow!("{e}"))?;
    let mut drained = [BallObservation {
        sequence: 0,
        timestamp_ns: 0,
        position: [0.0; 3],
    }; OBSERVATION_CAPACITY];
    let mut latest: Option<JointState> = None;
    let mut received_at = 0u64;
    let (mut ticks, mut overruns, mut telemetry_sequence) = (0u64, 0u64, 0u64);
    let mut deadline = monotonic_ns() + period_ns;
    let mut stopping = false;
    let mut last_reported = (u32::MAX, 0u32);
    loop {
        if stop.load(Ordering::SeqCst) && !stopping {
            stopping = true;
        }
        // Finish or abort a swing safely, then leave.
        if stopping
            && matches!(
                controller.phase,
                Phase::Idle | Phase::Tracking | Phase::Fault
            )
        {
            break;
        }
        let mut fresh = false;
        if per_state {
            // One tick per new state; the watchdog still runs on the wall clock.
            let wall = monotonic_ns();
            while let Some(sample) = states.receive().map_err(|e| err(&e))? {
                latest = Some(*sample);
                received_at = wall;
                fresh = true;
            }
            if !fresh {
                // A backend that clocks the loop sends its next state a period after the
                // last: spin for it from spin_us before (a sleep's wake-up would delay
                // the tick by tens of µs), as the own timer spins to its deadline.
                let due = received_at + period_ns;
                if args.clocked_by_backend && wall + spin_ns >= due && wall < due + spin_ns {
                    std::hint::spin_loop();
                    continue;
                }
                // No new state: wait, and once states are overdue tick as stale once a
                // period, so the watchdog runs on the wall clock even with the sim dead.
                if wall.saturating_sub(received_at) <= state_timeout_ns || wall < deadline {
                    std::thread::sleep(std::time::Duration::from_micros(20));
                    continue;
                }
                deadline = wall + period_ns;
            }
        } else {
            let late = sleep_until(deadline, spin_ns);
            let _ = jitter.record(late.max(1));
            deadline += period_ns;
            let now = monotonic_ns();
            if now > deadline {
                // Missed ticks are counted and skipped, never run back to back.
                let missed = (now - deadline) / period_ns + 1;
                overruns += missed;
                deadline += missed * period_ns;
            }
            let wall = monotonic_ns();
            while let Some(sample) = states.receive().map_err(|e| err(&e))? {
                latest = Some(*sample);
                received_at = wall;
            }
        }
        let Some(state) = latest else {
            continue;
        };
        let wall = monotonic_ns();
        let stale = wall.saturating_sub(received_at) > state_timeout_ns;
        // The backend's clock now: its last stamp plus the wall time since (0 when it
        // clocks the loop).
        let now = to_seconds(
            state.timestamp_ns
                + if per_state {
                    0
                } else {
                    wall.saturating_sub(received_at)
                },
        );
        let mut count = 0;
        while count < OBSERVATION_CAPACITY {
            let Some(o) = observations.receive().map_err(|e| err(&e))? else {
                break;
            };
            drained[count] = *o;
            count += 1;
        }
        // A pushed policy takes effect between episodes, never in a swing.
        if controller.phase == Phase::Idle
            && let Ok(mut pending) = slot.pending.try_lock()
            && let Some((version, policy)) = pending.take()
            && let Ok(old) = controller.set_policy(policy, version)
            && let Ok(mut retired) = slot.retired.try_lock()
        {
            *retired = Some(old);
        }
        // A new τ_des counts from the next commit, whatever the phase.
        if let Ok(mut pending) = slot.target.try_lock()
            && let Some(target) = pending.take()
        {
            controller.set_target(target);
        }
        let (began, commits) = (monotonic_ns(), controller.commits);
        let mut command = *controller.tick(now, &state, stale, &drained[..count]);
        if controller.commits != commits {
            let _ = commit_time.record((monotonic_ns() - began).max(1));
        }
        command.published_ns = monotonic_ns();
        commands.send_copy(command).map_err(|e| err(&e))?;
        let finished = controller.finished.take();
        if let Some(report) = finished {
            episodes.send_copy(report).map_err(|e| err(&e))?;
        }
        if let Some((recorder, _)) = recorder.as_mut() {
            recorder.push(&TickRecord {
                tick: ticks,
                now,
                stale,
                state,
                observation_count: count,
                observations: drained,
                policy_version: controller.policy_version,
                target: controller.target(),
                command,
                episode: finished,
            });
        }
        ticks += 1;
        // 10 Hz, and at once when the phase or the faults change.
        let changed = (controller.phase as u32, controller.faults) != last_reported;
        if ticks % 50 == 0 || changed {
            last_reported = (controller.phase as u32, controller.faults);
            telemetry_sequence += 1;
            let quantile = |q: f64| jitter.value_at_quantile(q) as f64 / 1e3;
            telemetry
                .send_copy(Telemetry {
                    sequence: telemetry_sequence,
                    timestamp_ns: state.timestamp_ns,
                    phase: controller.phase as u32,
                    faults: controller.faults,
                    policy_version: controller.policy_version,
                    ticks,
                    overruns,
                    jitter_p50_us: quantile(0.5),
                    jitter_p99_us: quantile(0.99),
                    jitter_p999_us: quantile(0.999),
                    jitter_max_us: jitter.max() as f64 / 1e3,
                    commit_p99_us: commit_time.value_at_quantile(0.99) as f64 / 1e3,
                    commit_max_us: commit_time.max() as f64 / 1e3,
                    episodes: controller.episodes,
                    ball: controller.estimate,
                    target: controller.target(),
                })
                .map_err(|e| err(&e))?;
        }
    }
    stop.store(true, Ordering::SeqCst);
    let _ = policy_thread.join();
    eprintln!(
        "rallyd: stopped after {ticks} ticks, {overruns} overruns, {} episodes",
        controller.episodes
    );
    if let Some((recorder, writer)) = recorder {
        let dropped = recorder.dropped();
        // Dropping the control thread's end lets the writer finish the file.
        drop(recorder);
        match writer.join() {
            Ok(Ok(())) => eprintln!(
                "rallyd: recorded {ticks} ticks to {}{}",
                args.record
                    .as_deref()
                    .map_or(String::new(), |p| p.display().to_string()),
                if dropped > 0 {
                    format!(", {dropped} dropped (the disk fell behind)")
                } else {
                    String::new()
                }
            ),
            Ok(Err(e)) => eprintln!("rallyd: the recording failed: {e:#}"),
            Err(_) => eprintln!("rallyd: the recorder thread panicked"),
        }
    }
    Ok(())
}
