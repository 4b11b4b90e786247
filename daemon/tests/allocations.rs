//! The live loop allocates and frees nothing once rallyd is set up: a whole episode —
//! tracking, commit, swing aimed anew on the way, retract — through [`Daemon::tick`] on real iceoryx2 ports,
//! with two policy pushes and a target change through the real request thread, the
//! recorder running, and a status poller subscribing to telemetry and episodes and
//! leaving again every 20 ms, as `rally status` and a learner do, and a fault (the
//! backend's FAULT flag) with its controlled stop and restart. rally's own code is counted under the testkit's counting allocator
//! on top of rallyd's own (this thread, the loop's: the request and recorder threads
//! allocate as they like): nothing at all but iceoryx2's per-sample cell, which rallyd's
//! pool takes, so the system allocator sees nothing from the loop either. Each command
//! names the newest observation taken in (what latency tracing matches on), and the
//! recording replays through the same step to the same commands and report.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use nalgebra::{DVector, Vector3};
use rally_core::ball::{BallState, FlightModel, Throw, throw::aim};
use rally_core::hitting::{ACTION_DIM, Timing};
use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::{
    BallObservation, JointState, Phase, PolicyAnswer, PolicyMessage, TargetRequest,
};
use rally_ipc::{Client, services, to_ns};
use rally_program::clock::monotonic_ns;
use rally_testkit::{Domain, within, workspace_root};
use rallyd::allocator::{LoopAllocator, loop_allocations, mark_loop_thread, pool_allocations};
use rallyd::config::RallydConfig;
use rallyd::pacer::Wake;
use rallyd::record::replay;
use rallyd::run::{Daemon, Options};
use rallyd::step::Mode;

#[global_allocator]
static GLOBAL: LoopAllocator = LoopAllocator;

/// Both timings, one after the other: the confident one asks for the crossing's
/// covariance every tracking tick. (Not as two tests: two daemons in one process would
/// share iceoryx2's process-wide state, which one's shutdown disturbs in the other.)
#[test]
fn a_whole_episode_with_two_pushes_and_a_target_change_allocates_and_frees_nothing() {
    episode("drawn", Timing::Drawn);
    episode("confident", Timing::Confident { sigma: 0.04 });
}

/// What `rally status` and a learner do, again and again until `polling` is cleared:
/// subscribe to telemetry and episodes, read a sample, leave. Returns how often.
fn poll_status(prefix: &str, polling: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    let prefix = prefix.to_owned();
    std::thread::spawn(move || {
        let mut polls = 0;
        while polling.load(std::sync::atomic::Ordering::Relaxed) {
            let node = rally_ipc::open_node_with_prefix("status", Some(&prefix)).unwrap();
            let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
            let episodes = services::EPISODES.subscriber(&node).unwrap();
            let _ = rally_testkit::next(&telemetry, Duration::from_millis(30));
            let _ = episodes.receive();
            polls += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
        polls
    })
}

/// Pushes `policy` and waits for rallyd's answer.
fn push(client: &Client<PolicyMessage, PolicyAnswer>, policy: &GaussianPolicy) -> PolicyAnswer {
    let message = PolicyMessage::from_policy(policy).unwrap();
    let pending = client.send_copy(*message).unwrap();
    within(Duration::from_secs(5), || {
        pending.receive().unwrap().map(|a| *a)
    })
    .expect("an answer")
}

fn episode(name: &str, timing: Timing) {
    let domain = Domain::new(&format!("allocations_{name}"));
    let node = domain.node();
    let states = services::JOINT_STATE.publisher(&node).unwrap();
    let observations = services::OBSERVATIONS.publisher(&node).unwrap();
    let commands = services::JOINT_COMMAND.subscriber(&node).unwrap();
    let policies = services::POLICY.client(&node).unwrap();
    let targets = services::TARGET.client(&node).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("ticks.jsonl");
    let mut config = RallydConfig::default();
    config.files.resolve(&workspace_root().join("config"));
    config.hitting.timing = timing;
    // The fault below ends with its cause: this test ticks far faster than the wall
    // clock, which `fault_clear` counts in.
    config.control.fault_clear = 0.0;
    let rest: [f64; 7] = std::array::from_fn(|j| config.control.rest[j]);
    let options = Options {
        config,
        mode: Mode::Lockstep,
        record: Some(recording.clone()),
        prefix: Some(domain.prefix.clone()),
    };
    let mut daemon = Daemon::start(&options, Arc::new(AtomicBool::new(false))).unwrap();
    let polling = Arc::new(AtomicBool::new(true));
    let poller = poll_status(&domain.prefix, polling.clone());
    // A ball aimed at (0.6, 0, 1.1), launched at 1 s and 0.8 s from the plane, seen
    // every 1/120 s; it sidespins, so its crossing moves after the commit and the stroke
    // is aimed anew on the way.
    let model = FlightModel::new(9.80665)
        .with_magnus(0.0022)
        .with_spin(Vector3::new(0.0, 0.0, 150.0));
    let start = Vector3::new(3.6, 0.0, 1.2);
    let target = Vector3::new(0.6, 0.0, 1.1);
    let throw = Throw {
        launch: BallState::new(start, aim(&model, &start, 0.11, &target, 0.8), 0.11),
        target,
        spin: model.spin,
        flight_time: 0.8,
    };
    let launched = 1.0;
    let (mut q, mut qd, mut accepted) = (rest, [0.0; 7], 0u64);
    let (mut next_frame, mut sequence, mut newest) = (launched, 0u64, 0u64);
    let (mut phases, mut traced) = ([false; 6], true);
    let (mut first_answer, mut second_answer, mut target_answer) = (None, None, None);
    mark_loop_thread();
    let (mut pool, mut system, mut sends) = (0, 0, 0);
    for tick in 0..2500u64 {
        let now = tick as f64 * 0.002;
        let mut state = JointState::tracking(tick + 1, to_ns(now), q, qd, accepted);
        // Late in the episode the backend reports FAULT for 0.1 s: a controlled stop, holds,
        // and a restart from the measured arm.
        if (1500..1550).contains(&tick) {
            state.status |= rally_ipc::messages::status::FAULT;
        }
        let _ = states.send_copy(state);
        if now >= next_frame && now < launched + 1.0 {
            let x = model.propagate(&throw.launch.to_vector(), next_frame - launched, 0.001);
            sequence += 1;
            newest = sequence;
            let _ = observations.send_copy(BallObservation {
                sequence,
                timestamp_ns: to_ns(next_frame),
                position: [x[0], x[1], x[2]],
            });
            next_frame += 1.0 / 120.0;
        }
        // Idle: the first push is swapped in at once. In the swing: the second waits for
        // the episode to end. While tracking: a new τ_des for the next commit.
        if tick == 100 {
            let policy = GaussianPolicy::episodic(
                &DVector::from_element(ACTION_DIM, 0.01),
                &DVector::from_element(ACTION_DIM, 0.2),
            );
            first_answer = Some(push(&policies, &policy));
        }
        if tick == 600 {
            let pending = targets
                .send_copy(TargetRequest { target: [1.5, 0.2] })
                .unwrap();
            target_answer = within(Duration::from_secs(5), || {
                pending.receive().unwrap().map(|a| *a)
            });
        }
        if phases[Phase::Swing as usize] && second_answer.is_none() {
            let policy = GaussianPolicy::episodic(
                &DVector::from_element(ACTION_DIM, -0.01),
                &DVector::from_element(ACTION_DIM, 0.2),
            );
            second_answer = Some(push(&policies, &policy));
        }
        // The mailboxes are wait-free: give the request thread its 10 ms to answer.
        std::thread::sleep(Duration::from_micros(20));
        let wake = Wake {
            wall_ns: monotonic_ns(),
            late_ns: None,
            missed: 0,
        };
        // From the tenth tick on, every allocation and every free of a tick counts.
        let before = (
            pool_allocations(),
            loop_allocations(),
            daemon.samples_sent(),
        );
        daemon.tick(wake).unwrap();
        if tick >= 10 {
            pool += pool_allocations() - before.0;
            system += loop_allocations() - before.1;
            sends += daemon.samples_sent() - before.2;
        }
        while let Ok(Some(command)) = commands.receive() {
            traced &= command.observation_sequence == newest;
            (q, qd, accepted) = (command.q, command.qd, command.sequence);
        }
        phases[daemon.step().controller().phase() as usize] = true;
    }
    polling.store(false, std::sync::atomic::Ordering::Relaxed);
    let polls = poller.join().unwrap();
    assert!(polls >= 2, "status polled {polls} times");
    assert_eq!(first_answer.map(|a| (a.accepted, a.version)), Some((1, 2)));
    assert_eq!(second_answer.map(|a| (a.accepted, a.version)), Some((1, 3)));
    assert_eq!(target_answer.map(|a| a.accepted), Some(1));
    assert!(
        phases[Phase::Tracking as usize]
            && phases[Phase::Committed as usize]
            && phases[Phase::Swing as usize]
            && phases[Phase::Retract as usize],
        "{phases:?}"
    );
    let status = daemon.step().telemetry();
    assert_eq!(
        status.policy_version, 3,
        "the second push taken once the episode ended"
    );
    assert_eq!(status.episodes, 1);
    assert!(daemon.step().controller().reaims() > 0, "no re-aim");
    assert_eq!(status.faults, 0, "{status:?}");
    assert_eq!(
        status.fault_counts[2], 1,
        "the backend's FAULT, once: {status:?}"
    );
    assert!(
        phases[Phase::Fault as usize],
        "the fault's stop and holds were ticked"
    );
    assert_eq!(
        system, 0,
        "system allocations and frees on the loop thread in 2490 ticks"
    );
    assert_eq!(
        pool, sends,
        "the loop's only allocations are iceoryx2's, one per command sent, from the pool"
    );
    assert!(traced, "every command names the newest observation drained");
    let summary = daemon.finish();
    assert!(summary.contains("recorded every tick"), "{summary}");
    let replayed = replay(&recording).unwrap();
    assert_eq!(replayed.ticks, 2500);
    assert_eq!(replayed.divergence, None);
    assert_eq!(replayed.episodes.len(), 1);
    assert_eq!(replayed.episodes[0].policy_version, 2);
}
