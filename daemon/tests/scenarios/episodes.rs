//! The episode state machine through the step, on a synthetic backend and tracker (the
//! arm follows each command exactly; balls fly the drag model, seen at 120 Hz): what is
//! reported and when — a fault while idle reports nothing and does not hold up the next
//! ball, a ball lost to a fault is reported with the `fault` reason, a ball let go is
//! reported with its own state, one just past the area's edge is swung at the edge, the
//! ball at the hit is the filter's at the hit, and the first command starts from the arm
//! as measured, within the limits.

use nalgebra::Vector3;
use rally_core::ball::{BallState, FlightModel, Throw, throw::aim};
use rally_core::estimation::EstimatorConfig;
use rally_ipc::messages::{
    BallObservation, EpisodeReason, EpisodeReport, JointCommand, JointState, Phase, faults,
};
use rally_ipc::{to_ns, to_seconds};
use rally_testkit::fixtures;
use rallyd::config::RallydConfig;
use rallyd::controller::Controller;
use rallyd::inputs::Received;
use rallyd::step::{Input, Mode, Step};

const PERIOD: f64 = 0.002;

/// A step in lockstep with a perfect arm and a ball or two.
struct Bench {
    step: Step,
    q: [f64; 7],
    qd: [f64; 7],
    accepted: u64,
    tick: u64,
    /// Balls in the air: launch time, throw.
    balls: Vec<(f64, Throw)>,
    /// The flight they fly (spin and all).
    flight: FlightModel,
    next_frame: f64,
    observation_sequence: u64,
    reports: Vec<EpisodeReport>,
    commands: Vec<JointCommand>,
    phases: Vec<Phase>,
}

impl Bench {
    fn new(start: [f64; 7], start_speed: [f64; 7]) -> Self {
        Self::with_config(RallydConfig::default(), start, start_speed)
    }

    fn with_config(config: RallydConfig, start: [f64; 7], start_speed: [f64; 7]) -> Self {
        let controller = Controller::new(
            config,
            &fixtures::urdf(),
            &fixtures::promp(),
            fixtures::zero_policy(),
            &EstimatorConfig::rally(),
        )
        .unwrap();
        let step = Step::new(controller, Mode::Lockstep);
        Self {
            step,
            q: start,
            qd: start_speed,
            accepted: 0,
            tick: 0,
            balls: Vec::new(),
            flight: FlightModel::new(9.80665),
            next_frame: 0.0,
            observation_sequence: 0,
            reports: Vec::new(),
            commands: Vec::new(),
            phases: Vec::new(),
        }
    }

    fn now(&self) -> f64 {
        self.tick as f64 * PERIOD
    }

    /// A ball aimed at (0.6, y, z), launched now from 3 m, 0.85 s from the plane.
    fn throw(&mut self, y: f64, z: f64) {
        let model = self.flight;
        let start = Vector3::new(3.6, 0.0, 1.2);
        let target = Vector3::new(0.6, y, z);
        let throw = Throw {
            launch: BallState::new(start, aim(&model, &start, 0.11, &target, 0.85), 0.11),
            target,
            spin: model.spin,
            flight_time: 0.85,
        };
        self.balls.push((self.now(), throw));
        self.next_frame = self.now();
    }

    /// `ticks` ticks; with `silent` the backend publishes nothing (states stop).
    fn run(&mut self, ticks: u64, silent: bool) {
        self.run_seeing(ticks, silent, true);
    }

    /// [`Self::run`]; without `seeing`, the tracker sees nothing (the balls fly on).
    fn run_seeing(&mut self, ticks: u64, silent: bool, seeing: bool) {
        let model = self.flight;
        for _ in 0..ticks {
            let now = self.now();
            let mut observations = Vec::new();
            while self.next_frame <= now {
                for (launched, throw) in &self.balls {
                    let x = model.propagate(
                        &throw.launch.to_vector(),
                        self.next_frame - launched,
                        0.001,
                    );
                    if seeing && self.next_frame >= *launched && x[2] > 0.05 && x[0] > -1.0 {
                        self.observation_sequence += 1;
                        observations.push(Received {
                            message: BallObservation {
                                sequence: self.observation_sequence,
                                timestamp_ns: to_ns(self.next_frame),
                                position: [x[0], x[1], x[2]],
                            },
                            publisher: 2,
                        });
                    }
                }
                self.next_frame += 1.0 / 120.0;
            }
            let state = Received {
                message: JointState::tracking(
                    self.tick + 1,
                    to_ns(now),
                    self.q,
                    self.qd,
                    self.accepted,
                ),
                publisher: 1,
            };
            let states = if silent {
                &[][..]
            } else {
                std::slice::from_ref(&state)
            };
            // Lockstep: the wall clock runs on a period per tick, as a quiet machine's.
            let output = self.step.step(Input {
                wall_ns: 1_000_000_000 + to_ns(now),
                states,
                observations: &observations,
                policy: None,
                target: None,
                ipc_errors: 0,
            });
            if let Some(command) = output.command {
                if !silent && command.mode == rally_ipc::messages::CommandMode::Track as u32 {
                    (self.q, self.qd) = (command.q, command.qd);
                }
                self.accepted = command.sequence;
                self.commands.push(command);
            }
            self.reports.extend_from_slice(output.episodes.as_slice());
            self.phases.push(self.step.phase());
            self.tick += 1;
        }
    }
}

const REST: [f64; 7] = rally_core::robot::REST;

#[test]
fn a_fault_while_idle_reports_nothing_and_the_next_ball_is_swung_at() {
    let mut bench = Bench::new(REST, [0.0; 7]);
    bench.run(200, false);
    // The backend stalls for 0.4 s (past the 0.25 s lockstep timeout), at rest.
    bench.run(200, true);
    assert!(bench.step.faults() & faults::BACKEND_STALE != 0);
    // States are back: the fault ends once its cause has been gone for
    // `control.fault_clear` (0.1 s).
    bench.run(49, false);
    assert_eq!(
        bench.step.phase(),
        Phase::Fault,
        "the fault holds its clear time"
    );
    bench.run(2, false);
    assert!(
        bench.reports.is_empty(),
        "no report without an episode: {:?}",
        bench.reports
    );
    assert_eq!(
        bench.step.phase(),
        Phase::Idle,
        "at rest: idle at once, no retract"
    );
    bench.throw(0.0, 1.1);
    bench.run(1200, false);
    assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
    let report = bench.reports[0];
    assert_eq!(report.reason(), Some(EpisodeReason::Committed));
    // The ball at the hit is the filter's, tracked through the swing: close to where the
    // ball truly was then, and not the commit's prediction bit for bit.
    let (launched, throw) = bench.balls[0];
    let model = FlightModel::new(9.80665);
    let hit_time = to_seconds(report.predicted_time_ns);
    let truth = model.propagate(&throw.launch.to_vector(), hit_time - launched, 0.001);
    let filtered = Vector3::from(report.ball_at_hit);
    assert!(
        (filtered - Vector3::new(truth[0], truth[1], truth[2])).norm() < 0.01,
        "{filtered:?} against {truth:?}"
    );
    assert_ne!(report.ball_at_hit, report.predicted_position);
}

#[test]
fn a_ball_lost_to_a_fault_is_reported_with_the_fault_reason() {
    let mut bench = Bench::new(REST, [0.0; 7]);
    bench.run(50, false);
    bench.throw(0.0, 1.1);
    // Tracked for 0.2 s, then the backend goes silent.
    bench.run(100, false);
    assert_eq!(bench.step.phase(), Phase::Tracking);
    bench.run(200, true);
    assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
    let report = bench.reports[0];
    assert_eq!(report.reason(), Some(EpisodeReason::Fault));
    assert_eq!(report.committed, 0);
    // Its state is this ball's: the crossing it predicted, with T and τ_des.
    assert_eq!(report.context[..3], report.predicted_position);
    assert!(report.cost.is_nan(), "nothing was measured: no cost");
    // States are back while the ball still flies: it is not tracked again — one ball,
    // one report.
    bench.run(600, false);
    assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
}

/// A ball tracked and then unseen (the tracker went silent) before the commit is
/// reported `tracker lost`, with its own state; a ball seen again later is a new one.
#[test]
fn a_ball_that_goes_unseen_before_the_commit_is_reported_tracker_lost() {
    let mut bench = Bench::new(REST, [0.0; 7]);
    bench.run(50, false);
    bench.throw(0.0, 1.1);
    // Tracked for 0.1 s, then nothing more is seen of it.
    bench.run(50, false);
    assert_eq!(bench.step.phase(), Phase::Tracking);
    bench.run_seeing(400, false, false);
    assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
    let report = bench.reports[0];
    assert_eq!(report.reason(), Some(EpisodeReason::TrackerLost));
    assert_eq!(report.committed, 0);
    assert_eq!(report.context[..3], report.predicted_position);
    assert_eq!(bench.step.phase(), Phase::Idle);
}

#[test]
fn a_ball_let_go_is_reported_with_its_own_state() {
    let mut bench = Bench::new(REST, [0.0; 7]);
    bench.run(50, false);
    // 0.35 m beside the 1.2 m wide area.
    bench.throw(0.95, 1.1);
    bench.run(600, false);
    assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
    let report = bench.reports[0];
    assert_eq!(report.reason(), Some(EpisodeReason::OutOfReach));
    assert_eq!(report.context[..3], report.predicted_position);
    assert!((report.predicted_position[1] - 0.95).abs() < 0.05);
    assert!(report.theta.iter().all(|v| v.is_nan()), "no swing, no θ");
}

/// A ball crossing 3 cm above the area's top edge, 1.45 m: its prediction at the commit is
/// still centimetres uncertain, so it is swung at — aimed at the area's nearest point, on
/// its edge — unless `area_sigmas` is 0, which lets it go as out of reach.
#[test]
fn a_ball_predicted_just_past_the_areas_edge_is_swung_at_the_edge() {
    let played = |area_sigmas: f64| {
        let mut config = RallydConfig::default();
        config.hitting.area_sigmas = area_sigmas;
        let mut bench = Bench::with_config(config, REST, [0.0; 7]);
        bench.run(50, false);
        bench.throw(0.1, 1.48);
        bench.run(1200, false);
        assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
        bench.reports[0]
    };
    let swung = played(2.0);
    assert_eq!(swung.reason(), Some(EpisodeReason::Committed));
    let [_, y, z] = swung.predicted_position;
    assert!((z - 1.45).abs() < 1e-9, "aimed at z = {z}, not the edge");
    assert!((y - 0.1).abs() < 0.02, "aimed at y = {y}");
    let let_go = played(0.0);
    assert_eq!(let_go.reason(), Some(EpisodeReason::OutOfReach));
    assert!((let_go.predicted_position[2] - 1.48).abs() < 0.02);
}

#[test]
fn the_first_command_starts_from_the_arm_as_measured_within_the_limits() {
    // 0.5 rad from rest on every joint and moving at 1 rad/s.
    let start: [f64; 7] = std::array::from_fn(|j| {
        let (arm, _) = fixtures::arm();
        let joint = &arm.joints[j];
        (REST[j] + 0.5).clamp(joint.lower + 0.05, joint.upper - 0.05)
    });
    let mut bench = Bench::new(start, [1.0; 7]);
    bench.run(1500, false);
    let config = RallydConfig::default();
    let first = bench.commands[0];
    for j in 0..7 {
        let change = (first.qd[j] - 1.0) / PERIOD;
        assert!(
            change.abs() <= config.control.acceleration_limits[j] + 1e-9,
            "joint {j}: the first command changes q̇ at {change} rad/s²"
        );
    }
    for pair in bench.commands.windows(2) {
        for j in 0..7 {
            let change = (pair[1].qd[j] - pair[0].qd[j]) / PERIOD;
            assert!(change.abs() <= config.control.acceleration_limits[j] + 1e-9);
        }
    }
    assert_eq!(
        bench.phases.first(),
        Some(&Phase::Retract),
        "it goes home from where it is"
    );
    assert_eq!(bench.phases.last(), Some(&Phase::Idle));
    let last = bench.commands.last().unwrap();
    assert!(
        last.q.iter().zip(REST).all(|(q, r)| (q - r).abs() < 1e-9),
        "{:?}",
        last.q
    );
    assert!(bench.reports.is_empty());
}

/// A sidespinning ball, tracked by the 7-state filter (which flies no spin): its
/// crossing, predicted at the commit, moves as the ball curves. The stroke under way
/// follows it: aimed anew, its hit comes close to where and when the ball truly crosses
/// (the last aim is the report's), and the arm, told the handed-over setpoints, is at
/// the stroke's ρ at that moment — the hand-over has faded out, and the safety layer had
/// nothing to cut. Without re-aiming, the stroke meets the commit's prediction,
/// decimetres off.
#[test]
fn a_stroke_under_way_follows_the_prediction_to_the_balls_crossing() {
    let played = |reaim: bool| {
        let mut config = RallydConfig::default();
        config.hitting.reaim.enabled = reaim;
        let mut bench = Bench::with_config(config, REST, [0.0; 7]);
        bench.flight = FlightModel::new(9.80665)
            .with_magnus(0.0022)
            .with_spin(Vector3::new(0.0, 0.0, 150.0));
        bench.run(50, false);
        bench.throw(0.0, 1.1);
        bench.run(1200, false);
        assert_eq!(bench.reports.len(), 1, "{:?}", bench.reports);
        let report = bench.reports[0];
        assert_eq!(report.reason(), Some(EpisodeReason::Committed));
        assert_eq!(report.context[..3], report.predicted_position);
        // Where and when the ball truly crosses x = 0.6.
        let (launched, throw) = bench.balls[0];
        let mut t = launched;
        let mut x = throw.launch.to_vector();
        while x[0] > 0.6 {
            x = bench.flight.step(&x, 1e-5);
            t += 1e-5;
        }
        let hit_time = to_seconds(report.predicted_time_ns);
        let off = (Vector3::from(report.predicted_position) - Vector3::new(x[0], x[1], x[2]))
            .norm()
            + (hit_time - t).abs() * 6.0;
        // The commanded posture at the hit against the stroke's ρ.
        let tick = (hit_time / PERIOD).round() as usize;
        let at_hit = bench.commands[tick].q;
        let from_rho = (0..7)
            .map(|j| (at_hit[j] - report.rho[j]).abs())
            .fold(0.0, f64::max);
        (off, from_rho, bench.step.controller().reaims())
    };
    let (followed, from_rho, reaims) = played(true);
    let (committed, _, none) = played(false);
    assert_eq!(none, 0);
    assert!(reaims > 0, "no re-aim");
    // The premise: the crossing predicted at the commit is far off (the spin's curve).
    assert!(
        committed > 0.1,
        "the commit's prediction is {committed} m off"
    );
    // What is left is the 7-state filter's error 0.15 s ahead of a curving ball.
    assert!(
        followed < 0.25 * committed,
        "re-aimed {followed} m off, committed {committed} m off"
    );
    assert!(
        from_rho < 0.02,
        "the arm is {from_rho} rad from ρ at the hit"
    );
}
