//! The simulated world against physical truth: the core's flight model, free fall,
//! the restitution law; the arm's control against its commands; determinism.

use nalgebra::Vector3;
use rally_core::ball::{BallState, FlightModel, Throw};
use rally_core::movement::Demonstration;
use rally_core::scene::{RacketConfig, SimConfig};
use rally_sim::world::{BallEvent, World};

const URDF: &str = include_str!("../../../config/wam7.urdf");

fn world(config: SimConfig) -> World {
    World::new(URDF, config, 7).expect("the world builds")
}

fn throw(p: Vector3<f64>, v: Vector3<f64>, drag: f64) -> Throw {
    Throw {
        launch: BallState::new(p, v, drag),
        target: p,
        spin: Vector3::zeros(),
        flight_time: 1.0,
    }
}

/// Runs `periods` control periods, commanding the rest posture each one.
fn run(world: &mut World, periods: usize) {
    let rest: [f64; 7] = std::array::from_fn(|i| world.config.arm.rest[i]);
    for _ in 0..periods {
        world.drive(&rest, &[0.0; 7]);
        world.step_period();
    }
}

#[test]
fn a_ball_without_drag_falls_as_half_g_t_squared() {
    let mut config = SimConfig::default();
    config.ball.drag = Some(0.0);
    let mut world = world(config);
    let start = Vector3::new(3.0, 2.0, 6.0);
    world.launch(&throw(start, Vector3::zeros(), 0.0));
    run(&mut world, 500);
    let (p, _) = world.ball_state().unwrap();
    let t = world.time();
    let expected = start.z - 0.5 * world.config.physics.gravity * t * t;
    assert!((p.z - expected).abs() < 1e-3, "z {} vs {expected}", p.z);
    assert!((p.xy() - start.xy()).norm() < 1e-9);
}

#[test]
fn a_launched_ball_follows_the_cores_drag_flight() {
    let mut world = world(SimConfig::default());
    let drag = world.config.ball.properties().drag;
    let throw = throw(
        Vector3::new(3.5, 2.0, 1.5),
        Vector3::new(-6.0, -0.5, 5.0),
        drag,
    );
    world.launch(&throw);
    run(&mut world, 500);
    let (p, _) = world.ball_state().unwrap();
    let model = FlightModel::new(world.config.physics.gravity);
    let truth = model.propagate(&throw.launch.to_vector(), world.time(), 0.001);
    let error = (p - truth.fixed_rows::<3>(0)).norm();
    assert!(
        error < 1e-3,
        "{error} m off the RK4 flight after {} s",
        world.time()
    );
}

/// A ball launched spinning at 200 rad/s feels the Magnus force the core's flight
/// models: in the air, rapier keeps its spin and it follows the spinning flight.
#[test]
fn a_spinning_ball_follows_the_cores_spinning_flight() {
    let mut world = world(SimConfig::default());
    let ball = world.config.ball.properties();
    let spin = Vector3::new(20.0, 150.0, -130.0);
    let launched = Throw {
        spin,
        ..throw(
            Vector3::new(3.5, 2.0, 1.5),
            Vector3::new(-6.0, -0.5, 5.0),
            ball.drag,
        )
    };
    world.launch(&launched);
    run(&mut world, 400);
    let (p, _) = world.ball_state().unwrap();
    let model = FlightModel::new(world.config.physics.gravity).with_magnus(ball.magnus);
    let x0 = launched.launch.to_vector();
    let truth = model.with_spin(spin).propagate(&x0, world.time(), 0.001);
    let without = model.propagate(&x0, world.time(), 0.001);
    let error = (p - truth.fixed_rows::<3>(0)).norm();
    let bend = (truth - without).fixed_rows::<3>(0).norm();
    assert!(bend > 0.1, "the spin bends the path by {bend} m only");
    assert!(
        error < 2e-3,
        "{error} m off the spinning flight after {} s",
        world.time()
    );
}

/// Quadratic drag from rest: v(t) = v_t·tanh(g t / v_t), v_t = √(g/k). A shuttlecock
/// (k = 0.21 1/m) is within 1 % of its terminal 6.8 m/s after 2 s.
#[test]
fn a_dropped_shuttlecock_approaches_its_terminal_speed_as_tanh() {
    let mut config = SimConfig::default();
    config.ball.kind = rally_core::ball::BallKind::Shuttlecock;
    let mut world = world(config);
    let ball = world.config.ball.properties();
    let g = world.config.physics.gravity;
    let terminal = ball.terminal_speed(g);
    assert!((6.7..7.0).contains(&terminal), "v_t {terminal}");
    world.launch(&throw(
        Vector3::new(3.0, 2.0, 40.0),
        Vector3::zeros(),
        ball.drag,
    ));
    for seconds in [0.5, 1.0, 2.0] {
        while world.time() < seconds - 1e-9 {
            run(&mut world, 1);
        }
        let (_, v) = world.ball_state().unwrap();
        let t = world.time();
        let expected = terminal * (g * t / terminal).tanh();
        assert!(
            (-v.z - expected).abs() < 1e-3 * expected,
            "t {t}: falling at {} m/s, tanh law {expected}",
            -v.z
        );
    }
}

#[test]
fn the_arm_holds_its_rest_posture() {
    let mut world = world(SimConfig::default());
    let rest = world.config.arm.rest.clone();
    let mut worst: f64 = 0.0;
    for _ in 0..5000 {
        run(&mut world, 1);
        let state = world.arm_state();
        for (q, r) in state.q.iter().zip(&rest) {
            worst = worst.max((q - r).abs());
        }
    }
    eprintln!("rest: worst deviation {worst:.2e} rad over 10 s");
    assert!(worst < 1e-3, "drifted {worst} rad in 10 s");
}

/// A synthetic stroke played at half speed at 500 Hz: joint RMS error and the racket head.
#[test]
fn the_arm_tracks_a_demonstration() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/demos/demo_13.csv"
    ))
    .unwrap();
    let demo = Demonstration::parse_csv(&text, "demo_13.csv").unwrap();
    let mut config = SimConfig::default();
    config.arm.rest = demo.positions.column(0).iter().copied().collect();
    let mut world = world(config);
    // Played at half speed: the demonstration's follow-through asks the shoulder for
    // more than its torque limit at full speed, and a saturated motor lags by design.
    let k = 2 * demo.times.len() - 1;
    let column = |s: usize| -> [f64; 7] {
        let s = s.min(k - 1);
        let (a, b) = (s / 2, s.div_ceil(2));
        std::array::from_fn(|j| 0.5 * (demo.positions[(j, a)] + demo.positions[(j, b)]))
    };
    let (mut sum, mut count, mut worst_head) = (0.0, 0usize, 0.0f64);
    let head = world.arm.model.frame("racket_head").unwrap().clone();
    for s in 0..k - 1 {
        let (q, next) = (column(s + 1), column((s + 2).min(k - 1)));
        let qd: [f64; 7] = std::array::from_fn(|j| (next[j] - column(s)[j]) / (2.0 * 0.002));
        world.drive(&q, &qd);
        world.step_period();
        let state = world.arm_state();
        for (actual, wanted) in state.q.iter().zip(&q) {
            sum += (actual - wanted).powi(2);
            count += 1;
        }
        // The racket head against where the commanded posture puts it.
        let commanded = world.arm.model.pose(&q, &head).translation.vector;
        let mount = Vector3::from_column_slice(&world.config.arm.mount);
        let actual = world.head_pose_in_world().translation.vector - mount;
        worst_head = worst_head.max((commanded - actual).norm());
    }
    let rms = (sum / count as f64).sqrt();
    eprintln!(
        "tracking: RMS joint error {rms:.2e} rad, worst racket-head error {worst_head:.2e} m"
    );
    assert!(rms < 5e-3, "RMS joint error {rms} rad");
    assert!(worst_head < 0.01, "racket head {worst_head} m off");
}

/// The first racket contact within `periods`, commanding `command(period)`.
fn contact_of(
    world: &mut World,
    periods: usize,
    command: impl Fn(usize) -> ([f64; 7], [f64; 7]),
) -> Option<BallEvent> {
    for s in 0..periods {
        let (q, qd) = command(s);
        world.drive(&q, &qd);
        world.step_period();
        if let Some(event) = world
            .drain_events()
            .find(|e| matches!(e, BallEvent::Contact { .. }))
        {
            return Some(event);
        }
    }
    None
}

/// Newton's restitution law on the strings' normal, as the fast contact model the learner
/// and the contact-aware prior use (`rally_core::hitting::strike`) plays it: the relative
/// normal velocity after contact is −e times the one before, the tangential one kept.
/// Rapier meets e exactly against a fixed body but returns less against the motor-driven
/// multibody (0.70–0.76 for e = 0.8, depending on the posture and the swing, at any
/// substep count), so the fast model uses the calibrated `effective_restitution` (0.9 e).
/// This checks the ratio against the nominal e within 12 %, and the whole outgoing
/// velocity against the fast model's at the calibrated e within 6 % of the approach
/// speed (−2 % and +5 % measured here).
fn check_restitution(event: BallEvent, normal: &Vector3<f64>, racket: &RacketConfig) -> f64 {
    let BallEvent::Contact {
        t,
        v_in,
        v_out,
        racket_in,
        racket_out,
        ..
    } = event
    else {
        unreachable!()
    };
    let e = racket.restitution;
    let before = (v_in - racket_in).dot(normal);
    let after = (v_out - racket_out).dot(normal);
    assert!(before < 0.0, "approaching");
    let ratio = -after / before;
    assert!(
        (ratio - e).abs() < 0.12 * e,
        "relative normal velocity ratio {ratio} vs e = {e}"
    );
    let relative = v_in - racket_in;
    let fast = racket_in + relative
        - (1.0 + racket.effective_restitution()) * relative.dot(normal) * normal;
    let off = (v_out - fast).norm() / relative.norm();
    eprintln!(
        "contact: e {ratio:.3} of nominal {e}; rapier and the fast model {:.1} % apart",
        100.0 * off
    );
    assert!(
        off < 0.06,
        "rapier's ball leaves at {v_out}, the fast model's at {fast}: {:.1} % apart",
        100.0 * off
    );
    t
}

#[test]
fn a_ball_bounces_off_the_still_racket_by_its_restitution() {
    let mut world = world(SimConfig::default());
    let head = world.head_pose_in_world();
    let normal = head * Vector3::z();
    let speed = 5.0;
    let start = head.translation.vector + normal * 0.3;
    world.launch(&throw(start, -normal * speed, 0.0));
    let rest: [f64; 7] = std::array::from_fn(|i| world.config.arm.rest[i]);
    let event =
        contact_of(&mut world, 200, |_| (rest, [0.0; 7])).expect("the ball hits the racket");
    let t = check_restitution(event, &normal, &world.config.racket);
    // It reaches the strings 0.3 m − radius away at ≈ 5 m/s (gravity adds little).
    let expected = (0.3 - world.config.ball.properties().radius) / speed;
    assert!((t - expected).abs() < 0.004, "contact at {t} vs {expected}");
}

/// A spinning ball on the still strings, against the fast model's grip-or-slide contact
/// (`rally_core::hitting::StringContact`) at the calibrated restitution and friction:
/// 150 rad/s of topspin about an axis in the face slips 3 m/s on the strings. Coulomb's
/// law with the strings' μ = 0.3 would stop that slip (1.3 m/s across the face); rapier's
/// multibody contact limits its friction by a fraction of the normal impulse
/// (`MULTIBODY_FRICTION`, 0.15: 0.124 m/s at μ 0.1 and 0.384 m/s at 0.3 measured here),
/// so the ball slides, leaving with 0.38 m/s across the face and 20 % less spin. Rapier's
/// tangential change is checked against the model's within 15 %, the spin within 5 % of
/// its own.
#[test]
fn a_spinning_ball_leaves_the_still_racket_as_the_fast_model_says() {
    use rally_core::hitting::StringContact;
    let mut world = world(SimConfig::default());
    let head = world.head_pose_in_world();
    let normal = head * Vector3::z();
    let across = head * Vector3::x();
    let speed = 5.0;
    let start = head.translation.vector + normal * 0.3;
    let spin = across * 150.0;
    world.launch(&Throw {
        spin,
        ..throw(start, -normal * speed, 0.0)
    });
    let rest: [f64; 7] = std::array::from_fn(|i| world.config.arm.rest[i]);
    let Some(BallEvent::Contact { v_in, v_out, .. }) =
        contact_of(&mut world, 200, |_| (rest, [0.0; 7]))
    else {
        panic!("the ball hits the racket")
    };
    let spin_out = world.ball_spin().expect("the ball");
    let racket = &world.config.racket;
    let strings = StringContact::new(
        racket.effective_restitution(),
        racket.friction * rally_core::scene::MULTIBODY_FRICTION,
        &world.config.ball.properties(),
    );
    let model = strings.rebound(&normal, &Vector3::zeros(), &v_in, &spin);
    let tangential = |v: Vector3<f64>| v - normal * v.dot(&normal);
    let (sim_kick, model_kick) = (tangential(v_out - v_in), tangential(model.velocity - v_in));
    eprintln!(
        "spinning contact: across the face rapier {:.3} m/s, the model {:.3} m/s; spin rapier {:.1}, the model {:.1} rad/s",
        sim_kick.norm(),
        model_kick.norm(),
        spin_out.norm(),
        model.spin.norm()
    );
    assert!(model_kick.norm() > 0.25, "the model's kick {model_kick}");
    assert!(
        (sim_kick - model_kick).norm() < 0.15 * model_kick.norm(),
        "across the face: rapier {sim_kick}, the model {model_kick}"
    );
    assert!(
        (spin_out - model.spin).norm() < 0.05 * spin.norm(),
        "spin: rapier {spin_out}, the model {}",
        model.spin
    );
}

/// The same with the racket swinging into the ball: J1 turning at 1 rad/s.
#[test]
fn a_ball_bounces_off_the_swinging_racket_by_its_restitution() {
    let mut world = world(SimConfig::default());
    let rest: [f64; 7] = std::array::from_fn(|i| world.config.arm.rest[i]);
    let swing = move |s: usize| {
        let mut q = rest;
        q[0] += 0.002 * s as f64;
        let mut qd = [0.0; 7];
        qd[0] = 1.0;
        (q, qd)
    };
    // Where the head will be 50 periods (0.1 s) into the swing; the ball arrives then.
    let head_then = {
        let (q, _) = swing(50);
        let frame = world.arm.model.frame("racket_head").unwrap().clone();
        let mount = nalgebra::Isometry3::translation(0.0, 0.0, world.config.arm.mount[2]);
        mount * world.arm.model.pose(&q, &frame)
    };
    let normal = head_then * Vector3::z();
    let speed = 4.0;
    let start = head_then.translation.vector + normal * (0.4 + 0.02);
    world.launch(&throw(start, -normal * speed, 0.0));
    let event = contact_of(&mut world, 200, swing).expect("the ball hits the racket");
    check_restitution(event, &normal, &world.config.racket);
}

#[test]
fn lockstep_runs_are_bit_identical() {
    let states = || {
        let mut w = world(SimConfig::default());
        let throw = w.random_throw();
        w.launch(&throw);
        let mut trace = Vec::new();
        for s in 0..400 {
            let mut q: [f64; 7] = std::array::from_fn(|i| w.config.arm.rest[i]);
            q[0] += 0.3 * (s as f64 * 0.01).sin();
            w.drive(&q, &[0.0; 7]);
            w.step_period();
            let state = w.arm_state();
            trace.push((state.q, w.ball_state().unwrap().0));
        }
        trace
    };
    let (a, b) = (states(), states());
    assert!(a.iter().zip(&b).all(|(x, y)| {
        x.0.map(f64::to_bits) == y.0.map(f64::to_bits)
            && x.1
                .iter()
                .zip(y.1.iter())
                .all(|(u, v)| u.to_bits() == v.to_bits())
    }));
}

/// The world behind the backend shell, told to hold at full swing speed: the arm
/// brakes along its path within the shell's limits and half its motors' torque (not a
/// freeze), and comes to rest where the stop ends.
#[test]
fn told_to_hold_at_speed_the_simulated_arm_brakes_to_rest_within_the_limits() {
    use rally_backend_shell::{Arm, Contract, Drive};
    use rally_ipc::messages::JointCommand;
    let mut backend = rally_sim::backend::Backend::new(world(SimConfig::default()), None);
    let config = backend.contract();
    let period = config.period;
    let rest: [f64; 7] = std::array::from_fn(|i| backend.world.config.arm.rest[i]);
    let mut contract = Contract::new(config, &rest);
    let mut measured = backend.read();
    // Accelerate joints 1 and 4 to 2 rad/s along a ramp that is a consistent motion.
    let mut sequence = 0;
    for k in 1..=100u64 {
        let t = k as f64 * period;
        let speed = (20.0 * t).min(2.0);
        let travel = if t <= 0.1 {
            10.0 * t * t
        } else {
            0.1 + 2.0 * (t - 0.1)
        };
        let (mut q, mut qd) = (rest, [0.0; 7]);
        for j in [0, 3] {
            q[j] = rest[j] - travel;
            qd[j] = -speed;
        }
        sequence += 1;
        let now = backend.clock_ns();
        contract
            .receive(&JointCommand::track(sequence, now, q, qd, [0.0; 7]), now)
            .unwrap();
        let setpoint = contract.setpoint(now, &measured);
        backend.write(&setpoint);
        backend.advance();
        measured = backend.read();
    }
    let at_hold = measured;
    assert!(at_hold.qd[0] < -1.9, "swinging at {} rad/s", at_hold.qd[0]);
    let now = backend.clock_ns();
    contract
        .receive(&JointCommand::hold(sequence + 1, now, at_hold.q), now)
        .unwrap();
    let mut speeds = vec![at_hold.qd[0]];
    for _ in 0..150 {
        let now = backend.clock_ns();
        let setpoint = contract.setpoint(now, &measured);
        backend.write(&setpoint);
        backend.advance();
        measured = backend.read();
        speeds.push(measured.qd[0]);
    }
    assert_eq!(contract.drive(), Drive::Hold);
    // No freeze: the speed falls no faster than the brake's cap, never reverses, and the
    // arm is at rest by the end.
    let cap = backend.world.config.arm.brake_acceleration[0];
    for pair in speeds.windows(2) {
        let deceleration = (pair[1] - pair[0]).abs() / period;
        assert!(deceleration < cap, "{deceleration} rad/s² in {speeds:?}");
    }
    assert!(
        speeds[1] < -1.5,
        "still moving a period after the hold: {}",
        speeds[1]
    );
    // The motors settle onto where the stop ended with a small overshoot, no swing back.
    assert!(speeds.iter().all(|v| *v < 0.1), "it swung back: {speeds:?}");
    assert!(
        measured.qd.iter().all(|v| v.abs() < 0.02),
        "{:?}",
        measured.qd
    );
    // It stopped along its motion, beyond where it was told to hold.
    assert!(
        measured.q[0] < at_hold.q[0] - 0.02,
        "{} after {}",
        measured.q[0],
        at_hold.q[0]
    );
}

/// The net is a collider: a ball driven into it touches it at its face and drops on the
/// near side; a ball lobbed over it lands beyond, neither of them struck.
#[test]
fn the_net_stops_a_low_ball_and_lets_a_high_one_over() {
    let mut world = world(SimConfig::default());
    let court = world.config.court.clone();
    let radius = world.config.ball.properties().radius;
    let mut fly = |v: Vector3<f64>| {
        world.launch(&throw(Vector3::new(1.0, 0.5, 1.0), v, 0.0));
        let mut events = Vec::new();
        for _ in 0..1500 {
            world.step_period();
            events.extend(world.drain_events());
        }
        events
    };
    let low = fly(Vector3::new(6.0, 0.0, 0.0));
    let touch = low.iter().find_map(|e| match e {
        BallEvent::Net { p, .. } => Some(*p),
        _ => None,
    });
    let touch = touch.expect("the low ball touches the net");
    assert!(
        (touch.x - (court.net_x - 0.01 - radius)).abs() < 0.01,
        "{touch}"
    );
    let landing = low.iter().find_map(|e| match e {
        BallEvent::Landing { p, struck, .. } => Some((*p, *struck)),
        _ => None,
    });
    let (landing, struck) = landing.expect("it lands");
    assert!(landing.x < court.net_x && !struck, "{landing}");
    let high = fly(Vector3::new(4.0, 0.0, 6.0));
    assert!(!high.iter().any(|e| matches!(e, BallEvent::Net { .. })));
    let landing = high.iter().find_map(|e| match e {
        BallEvent::Landing { p, .. } => Some(*p),
        _ => None,
    });
    assert!(landing.is_some_and(|p| p.x > court.net_x), "{landing:?}");
}
