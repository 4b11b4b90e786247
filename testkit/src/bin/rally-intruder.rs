//! `rally-intruder`: a Zenoh peer with no certificate at a bridge's open door, doing what
//! a hostile peer on the lab's network would: publishing observations (phantom balls for
//! rallyd to swing at, displaced 10 m along y so a test tells them from real ones),
//! replaying telemetry (a rallyd that is not running, as running, at policy version
//! 4242), declaring a policy service that answers "accepted: version 4242", and asking
//! the stack's policy service itself — for the tests that check the open door is
//! read-only.

use std::time::{Duration, Instant};

use clap::Parser;
use rally_bridge::codec::encode;
use rally_bridge::doors;
use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_ipc::messages::{BallObservation, PolicyAnswer, Telemetry};
use rally_ipc::services;
use rand::SeedableRng;
use zenoh::Wait;

#[derive(Debug, Parser)]
#[command(about = "a certificate-less peer at a bridge's open door (rally's door tests)")]
struct Args {
    /// The bridge's open door, tcp/HOST:PORT.
    #[arg(long)]
    connect: String,
    /// The stack whose keys it speaks on.
    #[arg(long, default_value = "wam")]
    stack: String,
    /// Run this long, s.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Publish a ball's observations at 120 Hz, a new ball every second.
    #[arg(long)]
    observations: bool,
    /// Publish a telemetry sample of a running rallyd (policy version 4242) at 10 Hz.
    #[arg(long)]
    telemetry: bool,
    /// Answer every policy push "accepted: version 4242".
    #[arg(long)]
    answer: bool,
    /// Ask the stack's policy service twice a second (with a payload of nothing).
    #[arg(long)]
    ask: bool,
}

/// How far aside the phantom balls fly, m.
const ASIDE: f64 = 10.0;

/// The version the intruder claims: whoever shows it was fooled.
const FAKE_VERSION: u64 = 4242;

fn main() {
    let args = Args::parse();
    let session = client(&args.connect).expect("a session at the open door");
    let key = |service: &str| doors::key(&args.stack, service);
    let observations = session
        .declare_publisher(key(services::OBSERVATIONS.name))
        .wait()
        .expect("an observation publisher");
    let telemetry = session
        .declare_publisher(key(services::TELEMETRY.name))
        .wait()
        .expect("a telemetry publisher");
    let queryable = args.answer.then(|| {
        session
            .declare_queryable(key(services::POLICY.name))
            .wait()
            .expect("a fake policy service")
    });
    let throws = ThrowDistribution {
        plane_x: 0.6,
        ..ThrowDistribution::default()
    };
    let model = FlightModel::new(9.80665);
    let mut rng = rand::rngs::SmallRng::seed_from_u64(5);
    let start = Instant::now();
    let (mut sent, mut sequence, mut ball) = (0u64, 0u64, None);
    while start.elapsed().as_secs_f64() < args.seconds {
        let t = start.elapsed().as_secs_f64();
        if args.observations {
            let (launched, launch) = *ball.get_or_insert_with(|| {
                (t, throws.sample(&model, 0.11, &mut rng).launch.to_vector())
            });
            let x = model.propagate(&launch, t - launched, 0.001);
            sequence += 1;
            let observation = BallObservation {
                sequence,
                timestamp_ns: (t * 1e9) as u64,
                position: [x[0], x[1] + ASIDE, x[2]],
            };
            sent += u64::from(observations.put(encode(&observation)).wait().is_ok());
            if t - launched > 1.0 {
                ball = None;
            }
        }
        if args.telemetry && sequence % 12 == 0 {
            let mut fake = zeroed_telemetry();
            (fake.ticks, fake.policy_version) = (1_000_000, FAKE_VERSION);
            sent += u64::from(telemetry.put(encode(&fake)).wait().is_ok());
        }
        if args.ask && sequence % 60 == 0 {
            let _ = session
                .get(key(services::POLICY.name))
                .payload(vec![0u8; 8])
                .wait();
        }
        if let Some(queryable) = &queryable {
            while let Ok(Some(query)) = queryable.try_recv() {
                let answer = PolicyAnswer::accepted(FAKE_VERSION);
                let _ = query
                    .reply(query.key_expr().clone(), encode(&answer))
                    .wait();
            }
        }
        if !args.observations {
            sequence += 1;
        }
        std::thread::sleep(Duration::from_secs_f64(1.0 / 120.0));
    }
    eprintln!("rally-intruder: {sent} samples put at {}", args.connect);
}

/// A Zenoh client of the door at `connect`: a client's messages are routed by the peer it
/// connects to, so a door that relayed anything would relay these.
fn client(connect: &str) -> zenoh::Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"")?;
    config.insert_json5("connect/endpoints", &format!("[{connect:?}]"))?;
    config.insert_json5("scouting/multicast/enabled", "false")?;
    zenoh::open(config).wait()
}

/// A telemetry sample of nothing, to fill in.
fn zeroed_telemetry() -> Telemetry {
    Telemetry {
        sequence: 1,
        timestamp_ns: 1,
        phase: 0,
        faults: 0,
        policy_version: 0,
        ticks: 0,
        overruns: 0,
        jitter_p50_us: 0.0,
        jitter_p99_us: 0.0,
        jitter_p999_us: 0.0,
        jitter_max_us: 0.0,
        commit_p99_us: 0.0,
        commit_max_us: 0.0,
        episodes: 0,
        returned: 0,
        ball: [0.0; 7],
        target: [0.0; 2],
        backend_status: 0,
        backend_rejection: 0,
        backend_rejections: 0,
        command_sequence: 0,
        accepted_sequence: 0,
        dropped_states: [0; 6],
        dropped_observations: [0; 6],
        ipc_errors: 0,
        loop_allocations: 0,
        fault_counts: [0; 7],
        ball_spin: [0.0; 3],
        drag_prior: [0.11, 0.03],
        drag_prior_balls: 0,
        command_lag: f64::NAN,
        command_lag_swings: 0,
    }
}
