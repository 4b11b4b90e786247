//! End-to-end latency across real processes. This benchmark is rallyd's backend and its
//! tracker: a backend that mirrors each command into the next joint state (as
//! ros2_control's mock hardware does) at 500 Hz, and a tracker that publishes thrown balls'
//! positions stamped at their "capture". rallyd tracks them, commits and swings as usual.
//! It times, on CLOCK_MONOTONIC (one clock for both processes):
//! - observation → command: an observation's capture stamp to the publication of the
//!   first joint command whose `observation_sequence` covers it (rallyd has taken it in);
//! - state → command: a joint state's publication to that of the command rallyd
//!   computed from it (a command carries its state's stamp).
//!
//! Both end when rallyd publishes the command (its `published_ns`): from then on it is in
//! shared memory, and a backend's `receive()` has it one iceoryx2 hop later (about a
//! microsecond, see the IPC benchmark). Timing the arrival here instead would time this
//! process's own wake-ups, which a VM delays by milliseconds.
//!
//! rallyd runs twice: on its own 2 ms timer (real-time mode, independent of the backend's
//! clock) and clocked by the backend (`--clocked-by-backend`: one tick per state).
//! `target/release/latency [--seconds 100] [--observation-hz 1000] [--json]`

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Parser;
use rally_benches::latencies::{Latencies, histogram};
use rally_benches::mirror::{Mirror, publish_states};
use rally_benches::steal::CpuTimes;
use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_ipc::messages::{BallObservation, DOF};
use rally_ipc::{open_node_with_prefix, services};
use rally_program::clock::{monotonic_ns, setup_realtime, sleep_until};
use rally_testkit::Domain;
use rallyd::config::RallydConfig;
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "observation → command and state → command latency through rallyd")]
struct Args {
    /// How long each of the two runs measures, s.
    #[arg(long, default_value_t = 100.0)]
    seconds: f64,
    /// The tracker's mean rate, Hz. Its intervals are drawn uniformly within ±50 % so the
    /// observations fall at every phase of rallyd's tick; faster than a 120 Hz camera to
    /// gather 10⁵ samples in 100 s.
    #[arg(long, default_value_t = 1000.0)]
    observation_hz: f64,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// Observations remembered for matching, by sequence modulo this.
const RING: usize = 1 << 16;
/// Samples of the first half second are start-up, not measured.
const WARM_UP_NS: u64 = 500_000_000;

#[derive(Debug, Serialize)]
struct Run {
    obs_to_cmd: Latencies,
    state_to_cmd: Latencies,
    commands: u64,
    /// CPU time the hypervisor took meanwhile, %.
    steal_percent: f64,
    /// What rallyd did meanwhile, from its telemetry.
    episodes: u64,
    overruns: u64,
}

#[derive(Debug, Serialize)]
struct Report {
    seconds: f64,
    observation_hz: f64,
    own_timer: Run,
    clocked_by_backend: Run,
    /// The worse of the two runs.
    obs_to_cmd_p99_us: f64,
    /// With rallyd clocked by the backend; on its own timer a state waits for the tick.
    state_to_cmd_p99_us: f64,
}

fn main() {
    let args = Args::parse();
    let own_timer = run(&args, &[]);
    let clocked_by_backend = run(&args, &["--clocked-by-backend"]);
    let report = Report {
        seconds: args.seconds,
        observation_hz: args.observation_hz,
        obs_to_cmd_p99_us: own_timer
            .obs_to_cmd
            .p99_us
            .max(clocked_by_backend.obs_to_cmd.p99_us),
        state_to_cmd_p99_us: clocked_by_backend.state_to_cmd.p99_us,
        own_timer,
        clocked_by_backend,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return;
    }
    println!(
        "{} s per run, tracker at {} Hz (jittered), backend at 500 Hz; until rallyd publishes the command, µs:",
        report.seconds, report.observation_hz
    );
    println!("{}", Latencies::header());
    for (name, run) in [
        ("rallyd's own timer", &report.own_timer),
        ("clocked by the backend", &report.clocked_by_backend),
    ] {
        println!("{}", run.obs_to_cmd.row(&format!("{name}: obs → cmd")));
        println!("{}", run.state_to_cmd.row(&format!("{name}: state → cmd")));
    }
    for (name, run) in [
        ("own timer", &report.own_timer),
        ("clocked", &report.clocked_by_backend),
    ] {
        println!(
            "{name}: {} commands, {} episodes played, {} overruns, {:.1} % of the CPU time stolen by the host",
            run.commands, run.episodes, run.overruns, run.steal_percent
        );
    }
    println!(
        "obs → cmd p99 {:.0} µs (bar < 2100), state → cmd p99 {:.0} µs clocked by the backend (bar < 200)",
        report.obs_to_cmd_p99_us, report.state_to_cmd_p99_us
    );
}

/// One run of rallyd with `rallyd_args`, this process its backend and tracker.
fn run(args: &Args, rallyd_args: &[&str]) -> Run {
    let domain = Domain::new("latency");
    let config = RallydConfig::default();
    let period = (config.control.period * 1e9) as u64;
    let prefix = domain.prefix.clone();
    let node = open_node_with_prefix("latency", Some(&prefix)).expect("a node");
    let commands = services::JOINT_COMMAND
        .subscriber(&node)
        .expect("a command subscriber");
    let telemetry = services::TELEMETRY
        .subscriber(&node)
        .expect("a telemetry subscriber");
    let rallyd = domain.start("rallyd", rallyd_args);

    let stop = Arc::new(AtomicBool::new(false));
    let captured: Arc<Vec<AtomicU64>> = Arc::new((0..RING).map(|_| AtomicU64::new(0)).collect());
    let mut rest = [0.0; DOF];
    rest.copy_from_slice(&config.control.rest);
    let mirror = Arc::new(Mutex::new(Mirror::at(rest)));
    let backend = {
        let (prefix, stop, mirror) = (prefix.clone(), stop.clone(), mirror.clone());
        std::thread::spawn(move || publish_states(&prefix, period, &stop, &mirror))
    };
    let tracker = {
        let (prefix, stop, captured) = (prefix.clone(), stop.clone(), captured.clone());
        let (hz, plane_x) = (args.observation_hz, config.hitting.plane_x);
        std::thread::spawn(move || tracker(&prefix, hz, plane_x, &stop, &captured))
    };

    // Every command, matched to the state and the observations it reflects.
    let (mut obs_to_cmd, mut state_to_cmd) = (histogram(), histogram());
    let (mut covered, mut last_state, mut received) = (0u64, 0u64, 0u64);
    let start = monotonic_ns();
    let cpu = CpuTimes::now();
    let end = start + WARM_UP_NS + (args.seconds * 1e9) as u64;
    while monotonic_ns() < end {
        let Ok(Some(sample)) = commands.receive() else {
            // The subscriber buffers 64 commands: polling every half period loses none.
            std::thread::sleep(Duration::from_nanos(period / 2));
            continue;
        };
        let command = *sample;
        let at = command.published_ns;
        received += 1;
        if let Ok(mut m) = mirror.lock() {
            m.follow(&command);
        }
        let measuring = at > start + WARM_UP_NS;
        if command.timestamp_ns != last_state {
            last_state = command.timestamp_ns;
            if measuring {
                let _ = state_to_cmd.record(at.saturating_sub(command.timestamp_ns).max(1));
            }
        }
        while covered < command.observation_sequence {
            covered += 1;
            let stamp = captured[covered as usize % RING].load(Ordering::Acquire);
            if measuring && stamp > start + WARM_UP_NS {
                let _ = obs_to_cmd.record(at.saturating_sub(stamp).max(1));
            }
        }
    }
    stop.store(true, Ordering::SeqCst);
    let _ = backend.join();
    let _ = tracker.join();
    let mut last = None;
    while let Ok(Some(t)) = telemetry.receive() {
        last = Some(*t);
    }
    drop(rallyd);
    Run {
        obs_to_cmd: Latencies::of(&obs_to_cmd),
        state_to_cmd: Latencies::of(&state_to_cmd),
        commands: received,
        steal_percent: cpu.steal_percent_since(),
        episodes: last.map_or(0, |t| t.episodes),
        overruns: last.map_or(0, |t| t.overruns),
    }
}

/// Throws balls one after another and publishes their positions, each stamped with its
/// capture time, remembered by sequence for the receiver.
fn tracker(prefix: &str, hz: f64, plane_x: f64, stop: &AtomicBool, captured: &[AtomicU64]) {
    let _ = setup_realtime(0, false, None);
    let node = open_node_with_prefix("latency_tracker", Some(prefix)).expect("a node");
    let observations = services::OBSERVATIONS
        .publisher(&node)
        .expect("an observation publisher");
    let model = FlightModel::new(9.81);
    let throws = ThrowDistribution {
        plane_x,
        ..ThrowDistribution::default()
    };
    let mut rng = SmallRng::seed_from_u64(7);
    let mut sequence = 0u64;
    let mut ball = None;
    let (mut last, mut deadline) = (monotonic_ns(), monotonic_ns());
    while !stop.load(Ordering::SeqCst) {
        let interval = rng.random_range(0.5..1.5) / hz;
        deadline += (interval * 1e9) as u64;
        if sleep_until(deadline, 20_000, stop).is_none() {
            return;
        }
        let now = monotonic_ns();
        let dt = (now - last) as f64 * 1e-9;
        last = now;
        let state = match ball {
            Some(x) => model.propagate(&x, dt, 0.001),
            None => throws.sample(&model, 0.11, &mut rng).launch.to_vector(),
        };
        // A ball past the plane or on the floor: the next one.
        ball = (state[0] > plane_x - 0.3 && state[2] > 0.05).then_some(state);
        sequence += 1;
        captured[sequence as usize % RING].store(now, Ordering::Release);
        let _ = observations.send_copy(BallObservation {
            sequence,
            timestamp_ns: now,
            position: [state[0], state[1], state[2]],
        });
    }
}
