//! A tick allocates nothing once rallyd is set up: a whole episode — tracking, commit,
//! swing, retract — run through the controller, and handed to the recorder, under a
//! counting global allocator (counting this thread: the recorder's writer allocates as
//! it likes). Each of its commands names the newest observation taken in (what latency
//! tracing matches on), and the recording replays to the same commands.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{DVector, Vector3};
use rally_core::ball::{BallState, FlightModel, Throw, throw::aim};
use rally_core::estimation::EstimatorConfig;
use rally_core::hitting::Timing;
use rally_core::ipc::messages::{BallObservation, JointState, Phase, to_ns};
use rally_core::movement::ProMp;
use rally_core::policy::GaussianPolicy;
use rallyd::config::RallydConfig;
use rallyd::controller::Controller;
use rallyd::record::{OBSERVATION_CAPACITY, Recorder, Setup, TickRecord, replay};

struct Counting;

thread_local! {
    /// Set on a test's thread: only its allocations count, in its own counter.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_whole_episode_of_ticks_allocates_nothing_and_traces_its_observations() {
    episode(Timing::Drawn);
}

/// The confident timing asks for the crossing's covariance every tracking tick.
#[test]
fn confident_timing_allocates_nothing_either() {
    episode(Timing::Confident { sigma: 0.04 });
}

fn episode(timing: Timing) {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../");
    let urdf = std::fs::read_to_string(format!("{root}config/wam7.urdf")).unwrap();
    let promp: ProMp =
        serde_json::from_str(&std::fs::read_to_string(format!("{root}config/promp.json")).unwrap())
            .unwrap();
    let policy = GaussianPolicy::episodic(&DVector::zeros(14), &DVector::from_element(14, 0.5));
    let mut config = RallydConfig::default();
    config.hitting.timing = timing;
    let rest: [f64; 7] = std::array::from_fn(|j| config.control.rest[j]);
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("ticks.jsonl");
    let setup = Setup {
        config: config.clone(),
        urdf: urdf.clone(),
        promp: promp.clone(),
        estimator: EstimatorConfig::rally(),
        policy: policy.clone(),
    };
    let (_no_pushes, policies) = std::sync::mpsc::channel();
    let (mut recorder, writer) = Recorder::start(&recording, &setup, policies).unwrap();
    let mut controller =
        Controller::new(config, &urdf, &promp, policy, &EstimatorConfig::rally()).unwrap();
    let mut drained = [BallObservation {
        sequence: 0,
        timestamp_ns: 0,
        position: [0.0; 3],
    }; OBSERVATION_CAPACITY];
    COUNTED.with(|c| c.set(true));
    // A ball aimed at (0.6, 0, 1.1), 0.8 s away, seen every 1/120 s.
    let model = FlightModel::new(9.80665);
    let start = Vector3::new(3.6, 0.0, 1.2);
    let target = Vector3::new(0.6, 0.0, 1.1);
    let throw = Throw {
        launch: BallState::new(start, aim(&model, &start, 0.11, &target, 0.8), 0.11),
        target,
        flight_time: 0.8,
    };
    let mut state = JointState::tracking(0, 0, rest, [0.0; 7], 0);
    let mut observation = [BallObservation {
        sequence: 0,
        timestamp_ns: 0,
        position: [0.0; 3],
    }];
    let mut next_frame = 0.0;
    let (mut phases, mut counted_from) = ([false; 6], None);
    let (mut newest, mut traced) = (0, true);
    for tick in 0..2000u64 {
        let now = tick as f64 * 0.002;
        state.sequence = tick + 1;
        state.timestamp_ns = to_ns(now);
        let seen = if now >= next_frame && now < 1.0 {
            let x = model.propagate(&throw.launch.to_vector(), next_frame, 0.001);
            observation[0] = BallObservation {
                sequence: tick,
                timestamp_ns: to_ns(next_frame),
                position: [x[0], x[1], x[2]],
            };
            next_frame += 1.0 / 120.0;
            newest = tick;
            1
        } else {
            0
        };
        // From the tenth tick on, every allocation counts.
        if tick == 10 {
            counted_from = Some(allocations());
        }
        let command = *controller.tick(now, &state, false, &observation[..seen]);
        traced &= command.observation_sequence == newest;
        phases[controller.phase as usize] = true;
        drained[..seen].copy_from_slice(&observation[..seen]);
        recorder.push(&TickRecord {
            tick,
            now,
            stale: false,
            state,
            observation_count: seen,
            observations: drained,
            policy_version: controller.policy_version,
            target: controller.target(),
            command,
            episode: controller.finished.take(),
        });
        state.q = command.q;
        state.qd = command.qd;
    }
    let allocations = allocations() - counted_from.unwrap();
    COUNTED.with(|c| c.set(false));
    assert_eq!(recorder.dropped(), 0);
    drop(recorder);
    writer.join().unwrap().unwrap();
    let replayed = replay(&recording).unwrap();
    assert_eq!(replayed.ticks, 2000);
    assert_eq!(replayed.divergence, None);
    assert_eq!(replayed.episodes.len(), 1);
    assert!(
        phases[Phase::Tracking as usize]
            && phases[Phase::Swing as usize]
            && phases[Phase::Retract as usize],
        "{phases:?}"
    );
    assert_eq!(allocations, 0, "allocations in 1990 ticks");
    assert!(traced, "every command names the newest observation drained");
}
