//! `rally-hostile`: a backend and a tracker in one process that misbehave on request, for
//! the tests that check rallyd defends itself. As a backend it mirrors rallyd's commands
//! into its joint states at 500 Hz on its own CLOCK_MONOTONIC (since it started), as a
//! hardware adapter stamps them; as a tracker it throws synthetic balls at the hitting
//! area and publishes their positions at 120 Hz on the same clock. Then, as asked: a
//! NaN state, a state from the future or the past, a state sent late, commands
//! rejected, an observation from the future, a flood of outliers — or, alone, one
//! foreign command with the highest sequence there is.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_core::robot::{DOF, REST};
use rally_ipc::messages::{
    BallObservation, CommandMode, CommandRejection, JointCommand, JointState, status,
};
use rally_ipc::{open_node, services};
use rand::{RngExt, SeedableRng};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Fault {
    /// States with a NaN joint angle.
    Nan,
    /// States stamped 1000 s ahead.
    Future,
    /// States stamped a second back.
    Backwards,
    /// States stamped 0.
    Zero,
    /// States with a joint angle of 1e300.
    Huge,
    /// Every tracking command rejected as outside the range (holds accepted).
    Reject,
    /// A state held back 30 ms between its stamp and its sending, as a backend
    /// preempted there would (the states after it are prompt).
    Late,
}

#[derive(Debug, Parser)]
#[command(about = "a backend and tracker that misbehave on request (rally's fault tests)")]
struct Args {
    /// Run this long, s.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// The fault to inject as the backend.
    #[arg(long, value_enum)]
    fault: Option<Fault>,
    /// From this long after the start, s.
    #[arg(long, default_value_t = 1.0)]
    at: f64,
    /// For this many states (rejections: for the rest of the run).
    #[arg(long, default_value_t = 1)]
    count: u64,
    /// Throw a ball this often, s (0: no balls).
    #[arg(long, default_value_t = 0.0)]
    balls: f64,
    /// Stamp the tracker's first observation of the second ball 1000 s ahead.
    #[arg(long)]
    future_observation: bool,
    /// Publish finite outliers at this rate besides the balls, Hz.
    #[arg(long, default_value_t = 0.0)]
    flood: f64,
    /// Publish nothing but one command with sequence u64::MAX, then exit.
    #[arg(long)]
    foreign_command: bool,
}

fn main() {
    let args = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).expect("a signal handler");
    let node = open_node("rally-hostile").expect("a node");
    if args.foreign_command {
        let commands = services::JOINT_COMMAND
            .publisher(&node)
            .expect("the command publisher");
        let states = services::JOINT_STATE
            .subscriber(&node)
            .expect("a state subscriber");
        // The arm's own posture, so the command is accepted.
        let start = Instant::now();
        let state = loop {
            if let Ok(Some(s)) = states.receive() {
                break *s;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no backend");
            std::thread::sleep(Duration::from_millis(1));
        };
        let command = JointCommand::track(
            u64::MAX,
            state.timestamp_ns,
            state.q,
            [0.0; DOF],
            [0.0; DOF],
        );
        commands.send_copy(command).expect("the command goes out");
        std::thread::sleep(Duration::from_millis(200));
        return;
    }
    let states = services::JOINT_STATE
        .publisher(&node)
        .expect("the state publisher");
    let commands = services::JOINT_COMMAND
        .subscriber(&node)
        .expect("a command subscriber");
    let observations = services::OBSERVATIONS
        .publisher(&node)
        .expect("the observation publisher");
    let throws = ThrowDistribution {
        plane_x: 0.6,
        ..ThrowDistribution::default()
    };
    let model = FlightModel::new(9.80665);
    let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
    let started = Instant::now();
    let clock = |at: Instant| at.duration_since(started).as_nanos() as u64;
    let (period, frame) = (Duration::from_millis(2), 1.0 / 120.0);
    let (mut q, mut qd) = (REST, [0.0; DOF]);
    let (mut accepted, mut rejected, mut last_rejection) = (0u64, 0u64, CommandRejection::None);
    let (mut sequence, mut observation_sequence, mut flood_sequence) = (0u64, 0u64, 0u64);
    let (mut injected, mut thrown) = (0u64, 0u64);
    let mut ball: Option<(f64, rally_core::ball::Vector7)> = None;
    let (mut next_frame, mut next_ball, mut next_outlier) = (0.0, args.balls.max(0.5), 0.0);
    let mut deadline = started + period;
    while !stop.load(Ordering::SeqCst) && started.elapsed().as_secs_f64() < args.seconds {
        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        deadline += period;
        let now = clock(Instant::now());
        let t = now as f64 * 1e-9;
        let rejecting = args.fault == Some(Fault::Reject) && t >= args.at;
        while let Ok(Some(command)) = commands.receive() {
            let fresh = command.sequence > accepted;
            match command.mode() {
                Some(CommandMode::Track) if fresh && rejecting => {
                    rejected += 1;
                    last_rejection = CommandRejection::OutOfRange;
                }
                Some(CommandMode::Track) if fresh => {
                    (q, qd, accepted) = (command.q, command.qd, command.sequence);
                    last_rejection = CommandRejection::None;
                }
                Some(CommandMode::Hold) if fresh => {
                    (qd, accepted) = ([0.0; DOF], command.sequence);
                    last_rejection = CommandRejection::None;
                }
                _ => {
                    rejected += 1;
                    last_rejection = CommandRejection::Stale;
                }
            }
        }
        sequence += 1;
        let mut state = JointState::tracking(sequence, now, q, qd, accepted);
        state.rejected_commands = rejected;
        state.last_rejection = last_rejection as u32;
        if last_rejection != CommandRejection::None {
            state.status |= status::REJECTED;
        }
        if let Some(fault) = args.fault
            && fault != Fault::Reject
            && t >= args.at
            && injected < args.count
        {
            injected += 1;
            match fault {
                Fault::Nan => state.q[2] = f64::NAN,
                Fault::Future => state.timestamp_ns += 1_000_000_000_000,
                Fault::Backwards => state.timestamp_ns = now.saturating_sub(1_000_000_000),
                Fault::Zero => state.timestamp_ns = 0,
                Fault::Huge => state.q[0] = 1e300,
                Fault::Late => {
                    std::thread::sleep(Duration::from_millis(30));
                    deadline = Instant::now() + period;
                }
                Fault::Reject => {}
            }
        }
        let _ = states.send_copy(state);
        // The tracker: balls at 120 Hz and outliers at the flood rate, published in the
        // order they were seen.
        if args.balls > 0.0 && t >= next_ball {
            let throw = throws.sample(&model, 0.11, &mut rng);
            ball = Some((t, throw.launch.to_vector()));
            thrown += 1;
            next_ball = t + args.balls;
            next_frame = t;
        }
        loop {
            let frame_due = ball.is_some() && next_frame <= t;
            let outlier_due = args.flood > 0.0 && next_outlier <= t;
            let position = if frame_due && (!outlier_due || next_frame <= next_outlier) {
                let Some((launched, launch)) = ball else {
                    break;
                };
                let seen_at = next_frame;
                next_frame += frame;
                let x = model.propagate(&launch, seen_at - launched, 0.001);
                if x[0] < throws.plane_x - 0.5 || x[2] < 0.05 {
                    ball = None;
                    continue;
                }
                let future = args.future_observation && thrown == 2 && seen_at == launched;
                Some((
                    seen_at + if future { 1000.0 } else { 0.0 },
                    [x[0], x[1], x[2]],
                ))
            } else if outlier_due {
                let seen_at = next_outlier;
                next_outlier += 1.0 / args.flood;
                flood_sequence += 1;
                let outlier = [
                    rng.random_range(0.5..4.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(0.5..2.5),
                ];
                Some((seen_at, outlier))
            } else {
                None
            };
            let Some((seen_at, position)) = position else {
                break;
            };
            observation_sequence += 1;
            let _ = observations.send_copy(BallObservation {
                sequence: observation_sequence,
                timestamp_ns: (seen_at * 1e9) as u64,
                position,
            });
        }
    }
    eprintln!(
        "rally-hostile: {sequence} states, {thrown} balls, {flood_sequence} outliers, {rejected} commands rejected"
    );
}
