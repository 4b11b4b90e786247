//! A custom tracker feed: where a ball is, seen 120 times a second, stamped when it was
//! seen on the backend's clock. Here the "camera" is a synthetic launcher — a ball every
//! few seconds from 3–3.6 m, aimed through rallyd's hitting area, with noise of σ ≈ 3 mm (uniform in ±5 mm) —
//! and the backend's clock is read off its joint states, as any tracker that is not the
//! backend's own has to (the offset between the clocks, taken at each state).
//!
//! `cargo run --release --example custom_tracker -- [EVERY_S] [BALLS]`

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_ipc::messages::BallObservation;
use rally_ipc::{open_node, services};
use rand::{RngExt, SeedableRng};

fn main() {
    let mut args = std::env::args().skip(1);
    let every: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(3.0);
    let balls: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(u64::MAX);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).expect("a signal handler");
    let node = open_node("custom-tracker").expect("a node");
    let observations = services::OBSERVATIONS
        .publisher(&node)
        .expect("the one observation publisher");
    let states = services::JOINT_STATE
        .subscriber(&node)
        .expect("a state subscriber");

    let throws = ThrowDistribution {
        plane_x: 0.6,
        ..ThrowDistribution::default()
    };
    let model = FlightModel::new(9.80665);
    let mut rng = rand::rngs::SmallRng::seed_from_u64(11);
    // The backend's clock is its newest state's stamp plus the time since it arrived.
    let mut offset: Option<(u64, Instant)> = None;
    let backend_now = |offset: &Option<(u64, Instant)>| {
        offset.map(|(stamp, at)| stamp as f64 * 1e-9 + at.elapsed().as_secs_f64())
    };
    let (mut sequence, mut thrown) = (0u64, 0u64);
    let mut ball: Option<(f64, rally_core::ball::Vector7)> = None;
    let (mut next_ball, mut next_frame) = (None::<f64>, 0.0);
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(1));
        while let Ok(Some(state)) = states.receive() {
            offset = Some((state.timestamp_ns, Instant::now()));
        }
        let Some(now) = backend_now(&offset) else {
            continue;
        };
        let due = *next_ball.get_or_insert(now + 1.0);
        if ball.is_none() && now >= due {
            if thrown == balls {
                break;
            }
            ball = Some((
                now,
                throws.sample(&model, 0.11, &mut rng).launch.to_vector(),
            ));
            (thrown, next_frame) = (thrown + 1, now);
            next_ball = Some(now + every);
        }
        while let Some((launched, launch)) = ball
            && next_frame <= now
        {
            let x = model.propagate(&launch, next_frame - launched, 0.001);
            if x[0] < throws.plane_x - 0.5 || x[2] < 0.05 {
                ball = None;
                break;
            }
            let mut noise = || rng.random_range(-0.005..0.005);
            sequence += 1;
            let seen = BallObservation {
                sequence,
                timestamp_ns: (next_frame * 1e9) as u64,
                position: [x[0] + noise(), x[1] + noise(), x[2] + noise()],
            };
            if observations.send_copy(seen).is_err() {
                eprintln!("custom_tracker: an observation could not be sent");
            }
            next_frame += 1.0 / 120.0;
        }
    }
    eprintln!("custom_tracker: {thrown} balls, {sequence} observations");
}
