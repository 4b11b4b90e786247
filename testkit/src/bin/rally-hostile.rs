//! `rally-hostile`: a backend and a tracker in one process that misbehave on request, for
//! the tests that check rallyd defends itself. As a backend it mirrors rallyd's commands
//! into its joint states at 500 Hz on its own CLOCK_MONOTONIC (since it started), as a
//! hardware adapter stamps them; as a tracker it throws synthetic balls at the hitting
//! area and publishes their positions at 120 Hz on the same clock. Then, as asked: a
//! NaN state, a state from the future or the past, a state sent late, gaps in the
//! states, the FAULT flag, commands rejected, an observation from the future, a flood of
//! outliers — from a time on, or from the first command that moves a joint at a given
//! speed (mid-swing) — or, alone, one foreign command with the highest sequence there
//! is.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use rally_core::ball::{FlightModel, ThrowDistribution, Vector7};
use rally_core::robot::{DOF, REST};
use rally_ipc::messages::{
    BallObservation, CommandMode, CommandRejection, JointCommand, JointState, status,
};
use rally_ipc::{Publisher, Subscriber, open_node, services};
use rand::rngs::SmallRng;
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
    /// `--count` gaps of `--gap-ms` each, 200 ms apart: neither states sent nor commands
    /// read meanwhile, as a backend descheduled there would; on waking it publishes what
    /// it measured before it reads what queued (read, then update, then write, as
    /// ros2_control orders a cycle).
    Gap,
    /// The FAULT flag in `--count` states.
    Flag,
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
    /// Instead of at a time: from the first accepted command with a joint this fast,
    /// rad/s (mid-swing).
    #[arg(long)]
    at_speed: Option<f64>,
    /// For this many states (rejections: for the rest of the run; gaps: this many).
    #[arg(long, default_value_t = 1)]
    count: u64,
    /// How long each gap lasts, ms.
    #[arg(long, default_value_t = 12.0)]
    gap_ms: f64,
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

/// Time between two gaps, s.
const GAP_SPACING: f64 = 0.2;

fn main() {
    let args = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).expect("a signal handler");
    let node = open_node("rally-hostile").expect("a node");
    if args.foreign_command {
        foreign_command(&node);
        return;
    }
    let mut backend = Backend {
        states: services::JOINT_STATE
            .publisher(&node)
            .expect("the state publisher"),
        commands: services::JOINT_COMMAND
            .subscriber(&node)
            .expect("a command subscriber"),
        q: REST,
        qd: [0.0; DOF],
        accepted: 0,
        rejected: 0,
        last_rejection: CommandRejection::None,
        sequence: 0,
        injected: 0,
        since: None,
    };
    let mut tracker = Tracker::new(
        services::OBSERVATIONS
            .publisher(&node)
            .expect("the observation publisher"),
        &args,
    );
    let started = Instant::now();
    let clock = |at: Instant| at.duration_since(started).as_nanos() as u64;
    let period = Duration::from_millis(2);
    let mut deadline = started + period;
    while !stop.load(Ordering::SeqCst) && started.elapsed().as_secs_f64() < args.seconds {
        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        deadline += period;
        // Stalled (a busy machine), it skips the periods it missed, as an arm's
        // fixed-rate bus does, instead of sending them in a burst after the stall:
        // rallyd would take the newest of a burst and leave the state a test injected
        // in it unread.
        if deadline < Instant::now() {
            deadline = Instant::now() + period;
        }
        let t = clock(Instant::now()) as f64 * 1e-9;
        let woke_from_a_gap = if let Some(pause) = backend.gap(&args, t) {
            std::thread::sleep(pause);
            deadline = Instant::now() + period;
            true
        } else {
            false
        };
        let now = clock(Instant::now());
        if woke_from_a_gap {
            backend.publish(&args, now, &mut deadline);
            backend.take_commands(&args, now as f64 * 1e-9);
        } else {
            backend.take_commands(&args, now as f64 * 1e-9);
            backend.publish(&args, now, &mut deadline);
        }
        tracker.publish(&args, now as f64 * 1e-9);
    }
    eprintln!(
        "rally-hostile: {} states, {} balls, {} outliers, {} commands rejected",
        backend.sequence, tracker.thrown, tracker.outliers, backend.rejected
    );
}

/// Publishes one command with sequence u64::MAX at the arm's own posture.
fn foreign_command(node: &rally_ipc::Node) {
    let commands = services::JOINT_COMMAND
        .publisher(node)
        .expect("the command publisher");
    let states = services::JOINT_STATE
        .subscriber(node)
        .expect("a state subscriber");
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
}

/// The mirror backend and its misbehaviour.
struct Backend {
    states: Publisher<JointState>,
    commands: Subscriber<JointCommand>,
    q: [f64; DOF],
    qd: [f64; DOF],
    accepted: u64,
    rejected: u64,
    last_rejection: CommandRejection,
    sequence: u64,
    injected: u64,
    /// When the fault began, s (None: not yet).
    since: Option<f64>,
}

impl Backend {
    /// Whether the fault is on at `t`: past `--at`, or since a command moved a joint
    /// at `--at-speed`.
    fn faulting(&mut self, args: &Args, t: f64) -> bool {
        if self.since.is_none() {
            let fast = args
                .at_speed
                .is_some_and(|speed| self.qd.iter().any(|v| v.abs() >= speed));
            let due = args.at_speed.is_none() && t >= args.at;
            if fast || due {
                self.since = Some(t);
            }
        }
        self.since.is_some()
    }

    /// How long to pause now, if a gap is due.
    fn gap(&mut self, args: &Args, t: f64) -> Option<Duration> {
        if args.fault != Some(Fault::Gap) || !self.faulting(args, t) {
            return None;
        }
        let since = self.since.unwrap_or(t);
        let due = self.injected < args.count && t >= since + self.injected as f64 * GAP_SPACING;
        if !due {
            return None;
        }
        self.injected += 1;
        Some(Duration::from_secs_f64(args.gap_ms * 1e-3))
    }

    fn take_commands(&mut self, args: &Args, t: f64) {
        let rejecting = args.fault == Some(Fault::Reject) && self.faulting(args, t);
        while let Ok(Some(command)) = self.commands.receive() {
            let fresh = command.sequence > self.accepted;
            match command.mode() {
                Some(CommandMode::Track) if fresh && rejecting => {
                    self.rejected += 1;
                    self.last_rejection = CommandRejection::OutOfRange;
                }
                Some(CommandMode::Track) if fresh => {
                    (self.q, self.qd, self.accepted) = (command.q, command.qd, command.sequence);
                    self.last_rejection = CommandRejection::None;
                }
                Some(CommandMode::Hold) if fresh => {
                    (self.qd, self.accepted) = ([0.0; DOF], command.sequence);
                    self.last_rejection = CommandRejection::None;
                }
                _ => {
                    self.rejected += 1;
                    self.last_rejection = CommandRejection::Stale;
                }
            }
        }
    }

    /// The state of the arm at `now`, with the fault of this state if any.
    fn publish(&mut self, args: &Args, now: u64, deadline: &mut Instant) {
        self.sequence += 1;
        let mut state = JointState::tracking(self.sequence, now, self.q, self.qd, self.accepted);
        state.rejected_commands = self.rejected;
        state.last_rejection = self.last_rejection as u32;
        if self.last_rejection != CommandRejection::None {
            state.status |= status::REJECTED;
        }
        let in_states = !matches!(args.fault, None | Some(Fault::Reject | Fault::Gap));
        if in_states && self.faulting(args, now as f64 * 1e-9) && self.injected < args.count {
            self.injected += 1;
            match args.fault {
                Some(Fault::Nan) => state.q[2] = f64::NAN,
                Some(Fault::Future) => state.timestamp_ns += 1_000_000_000_000,
                Some(Fault::Backwards) => state.timestamp_ns = now.saturating_sub(1_000_000_000),
                Some(Fault::Zero) => state.timestamp_ns = 0,
                Some(Fault::Huge) => state.q[0] = 1e300,
                Some(Fault::Flag) => state.status |= status::FAULT,
                Some(Fault::Late) => {
                    std::thread::sleep(Duration::from_millis(30));
                    *deadline = Instant::now() + Duration::from_millis(2);
                }
                None | Some(Fault::Reject | Fault::Gap) => {}
            }
        }
        let _ = self.states.send_copy(state);
    }
}

/// Synthetic balls at 120 Hz and finite outliers, on the backend's clock.
struct Tracker {
    observations: Publisher<BallObservation>,
    throws: ThrowDistribution,
    model: FlightModel,
    rng: SmallRng,
    ball: Option<(f64, Vector7)>,
    next_frame: f64,
    next_ball: f64,
    next_outlier: f64,
    sequence: u64,
    thrown: u64,
    outliers: u64,
}

/// The tracker's frame period, s.
const FRAME: f64 = 1.0 / 120.0;

impl Tracker {
    fn new(observations: Publisher<BallObservation>, args: &Args) -> Self {
        Self {
            observations,
            throws: ThrowDistribution {
                plane_x: 0.6,
                ..ThrowDistribution::default()
            },
            model: FlightModel::new(9.80665),
            rng: SmallRng::seed_from_u64(3),
            ball: None,
            next_frame: 0.0,
            next_ball: args.balls.max(0.5),
            next_outlier: 0.0,
            sequence: 0,
            thrown: 0,
            outliers: 0,
        }
    }

    /// Everything seen up to `t`, in the order it was seen.
    fn publish(&mut self, args: &Args, t: f64) {
        if args.balls > 0.0 && t >= self.next_ball {
            let throw = self.throws.sample(&self.model, 0.11, &mut self.rng);
            self.ball = Some((t, throw.launch.to_vector()));
            self.thrown += 1;
            self.next_ball = t + args.balls;
            self.next_frame = t;
        }
        while let Some((seen_at, position)) = self.next_seen(args, t) {
            self.sequence += 1;
            let _ = self.observations.send_copy(BallObservation {
                sequence: self.sequence,
                timestamp_ns: (seen_at * 1e9) as u64,
                position,
            });
        }
    }

    /// The next frame of the ball or outlier due by `t`, whichever was seen first.
    fn next_seen(&mut self, args: &Args, t: f64) -> Option<(f64, [f64; 3])> {
        loop {
            let frame_due = self.ball.is_some() && self.next_frame <= t;
            let outlier_due = args.flood > 0.0 && self.next_outlier <= t;
            if frame_due && (!outlier_due || self.next_frame <= self.next_outlier) {
                let (launched, launch) = self.ball?;
                let seen_at = self.next_frame;
                self.next_frame += FRAME;
                let x = self.model.propagate(&launch, seen_at - launched, 0.001);
                if x[0] < self.throws.plane_x - 0.5 || x[2] < 0.05 {
                    self.ball = None;
                    continue;
                }
                let future = args.future_observation && self.thrown == 2 && seen_at == launched;
                let stamp = seen_at + if future { 1000.0 } else { 0.0 };
                return Some((stamp, [x[0], x[1], x[2]]));
            }
            if outlier_due {
                let seen_at = self.next_outlier;
                self.next_outlier += 1.0 / args.flood;
                self.outliers += 1;
                let outlier = [
                    self.rng.random_range(0.5..4.0),
                    self.rng.random_range(-2.0..2.0),
                    self.rng.random_range(0.5..2.5),
                ];
                return Some((seen_at, outlier));
            }
            return None;
        }
    }
}
