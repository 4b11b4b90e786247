//! `rally demo`: the simulated stack as far as it exists, end to end and as separate
//! processes over iceoryx2: `rally-sim` (the rapier3d world, real time), `rally tracker`
//! (the sim's ball through the 120 Hz noise model), and this process running the EKF on
//! the published observations, predicting each ball's hitting-plane crossing 0.3 s ahead
//! and checking it against the sim's own crossing event. rallyd does not hit yet and the
//! learned policy is not there, so the arm stays at rest and no ball is hit; the demo says
//! so.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use iceoryx2::prelude::*;
use nalgebra::Vector3;
use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::ipc::messages::{
    BallObservation, EventKind, JointState, LaunchRequest, LaunchResponse, SimEvent, to_seconds,
};
use rally_core::ipc::{PREFIX_VARIABLE, open_node_with_prefix, pub_sub, remove_domain, services};
use rally_core::tracking::Observation;

use crate::failure::Failure;
use crate::live::{ipc_failure, poll};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Number of balls to throw.
    #[arg(long, default_value_t = 5)]
    throws: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The demo's processes and its iceoryx2 domain, stopped and removed however it ends.
struct Stack {
    prefix: String,
    children: Vec<Child>,
}

impl Drop for Stack {
    fn drop(&mut self) {
        for child in &mut self.children {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
        }
        for child in &mut self.children {
            let _ = child.wait();
        }
        let _ = remove_domain(&self.prefix);
    }
}

const HORIZON: f64 = 0.3;

pub fn run(args: &Args) -> Result<(), Failure> {
    println!("rally demo — rally-sim (rapier3d, real time) throws table-tennis balls at the WAM;");
    println!(
        "rally tracker publishes them at 120 Hz with 3 mm noise and 2 % dropouts; rallyd tracks"
    );
    println!(
        "them, commits 0.45 s before each crossing and swings the arm at 500 Hz; this process"
    );
    println!("runs its own EKF on the feed, predicting each crossing 0.3 s ahead, and watches.\n");
    let here = std::env::current_exe().map_err(|e| Failure::Failed(e.into()))?;
    let sim_binary: PathBuf = here.with_file_name("rally-sim");
    let daemon_binary: PathBuf = here.with_file_name("rallyd");
    for binary in [&sim_binary, &daemon_binary] {
        if !binary.exists() {
            return Err(Failure::Failed(anyhow!(
                "{} is not built: run `cargo build --release --workspace` first (the README's demo command does)",
                binary.display()
            )));
        }
    }
    // The repository (target/release/rally → ../../): the processes read config/ from it.
    let root = here
        .parent()
        .and_then(|p| p.parent())
        .and_then(|p| p.parent())
        .filter(|root| root.join("config/wam7.urdf").exists())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    let prefix = format!("rally_demo_{}_", std::process::id());
    let mut stack = Stack {
        prefix: prefix.clone(),
        children: Vec::new(),
    };
    let spawn = |program: &PathBuf, arguments: &[&str]| -> Result<Child, Failure> {
        Command::new(program)
            .args(arguments)
            .current_dir(&root)
            .env(PREFIX_VARIABLE, &prefix)
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| Failure::Failed(anyhow!("starting {}: {e}", program.display())))
    };
    stack.children.push(spawn(&sim_binary, &["--realtime"])?);
    stack.children.push(spawn(&daemon_binary, &[])?);
    let seed = args.seed.to_string();
    stack.children.push(spawn(
        &here,
        &["tracker", "--source", "sim", "--seed", &seed],
    )?);

    let node = open_node_with_prefix("rally-demo", Some(&prefix))
        .map_err(|e| Failure::Failed(anyhow!(e)))?;
    let subscribe = |name| pub_sub::<SimEvent>(&node, name, 16);
    let events = subscribe(services::SIM_EVENTS)
        .map_err(|e| Failure::Failed(anyhow!(e)))?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc_failure("subscribing to events")(&e))?;
    let observations = pub_sub::<BallObservation>(&node, services::OBSERVATIONS, 0)
        .map_err(|e| Failure::Failed(anyhow!(e)))?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc_failure("subscribing to observations")(&e))?;
    let states = pub_sub::<JointState>(&node, services::JOINT_STATE, 1)
        .map_err(|e| Failure::Failed(anyhow!(e)))?
        .subscriber_builder()
        .create()
        .map_err(|e| ipc_failure("subscribing to joint states")(&e))?;
    let name: ServiceName = services::LAUNCH
        .try_into()
        .map_err(|e| ipc_failure("service name")(&e))?;
    let launcher = node
        .service_builder(&name)
        .request_response::<LaunchRequest, LaunchResponse>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| ipc_failure("opening the launch service")(&e))?
        .client_builder()
        .create()
        .map_err(|e| ipc_failure("launch client")(&e))?;
    poll(Duration::from_secs(10), || {
        states
            .receive()
            .map(|s| s.map(|_| ()))
            .map_err(|e| ipc_failure("joint states")(&e))
    })?
    .ok_or_else(|| Failure::Failed(anyhow!("rally-sim did not come up within 10 s")))?;
    // Let the tracker connect before the first ball.
    std::thread::sleep(Duration::from_millis(300));

    let config = EstimatorConfig::rally();
    let predictor = CrossingPredictor::new(&config);
    let mut filter = BallFilter::new(&config);
    println!(
        "{:>5} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "ball", "true y m", "true z m", "err y mm", "err z mm", "err t ms", "rallyd"
    );
    let (mut sum_y, mut sum_z, mut n, mut hits) = (0.0, 0.0, 0, 0);
    for ball in 1..=args.throws {
        filter.reset();
        let request = LaunchRequest {
            speed: 0.0,
            target: [0.0; 2],
            has_target: 0,
            has_seed: 1,
            seed: args.seed * 1000 + ball as u64,
        };
        let pending = launcher
            .send_copy(request)
            .map_err(|e| ipc_failure("launching")(&e))?;
        let launch = poll(Duration::from_secs(2), || {
            pending
                .receive()
                .map(|r| r.map(|r| *r))
                .map_err(|e| ipc_failure("launch response")(&e))
        })?
        .ok_or_else(|| Failure::Failed(anyhow!("the sim did not answer the launch")))?;
        let launched_at = to_seconds(launch.timestamp_ns);
        let (mut prediction, mut crossing, mut hit) = (None, None, false);
        let until = Instant::now() + Duration::from_secs(4);
        'ball: while Instant::now() < until {
            while let Some(o) = observations
                .receive()
                .map_err(|e| ipc_failure("observations")(&e))?
            {
                let t = to_seconds(o.timestamp_ns);
                if t < launched_at || crossing.is_some() {
                    continue;
                }
                let _ = filter.observe(&Observation::new(t, Vector3::from(o.position)));
                if prediction.is_none()
                    && let Some(estimate) = filter.estimate()
                    && let Some(p) = predictor.hitting(&estimate, launch.plane_x)
                    && p.crossing.time - t <= HORIZON
                {
                    prediction = Some(p.crossing);
                }
            }
            while let Some(event) = events.receive().map_err(|e| ipc_failure("events")(&e))? {
                if event.launch_id != launch.launch_id {
                    continue;
                }
                if event.kind == EventKind::Crossing as u32 {
                    crossing = Some((
                        to_seconds(event.timestamp_ns),
                        Vector3::from(event.position),
                    ));
                }
                // A racket contact that sends the ball back towards +x is a hit.
                if event.kind == EventKind::Contact as u32 && event.velocity[0] > 0.0 {
                    hit = true;
                }
                if event.kind == EventKind::Landing as u32 {
                    break 'ball;
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        hits += usize::from(hit);
        let verdict = if hit { "hit" } else { "missed" };
        match (crossing, prediction) {
            (Some((t, c)), Some(p)) => {
                let e = Vector3::new(p.time - t, p.position.y - c.y, p.position.z - c.z);
                println!(
                    "{ball:>5} {:>10.3} {:>10.3} {:>10.2} {:>10.2} {:>10.2} {verdict:>12}",
                    c.y,
                    c.z,
                    e.y * 1e3,
                    e.z * 1e3,
                    e.x * 1e3
                );
                sum_y += e.y.abs();
                sum_z += e.z.abs();
                n += 1;
            }
            (Some((_, c)), None) => println!(
                "{ball:>5} {:>10.3} {:>10.3}   no prediction 0.3 s ahead {verdict:>10}",
                c.y, c.z
            ),
            (None, _) => println!("{ball:>5}   met the racket before the plane {verdict:>22}"),
        }
        // The arm retracts after a swing; the next ball waits for it.
        std::thread::sleep(Duration::from_millis(1500));
    }
    if n > 0 {
        println!(
            "\nmean absolute error 0.3 s ahead over {n} balls: y {:.2} mm, z {:.2} mm",
            sum_y / n as f64 * 1e3,
            sum_z / n as f64 * 1e3
        );
    }
    println!(
        "\nrallyd hit {hits} of {} balls with the zero policy: θ = 0 plays the ProMP's mean",
        args.throws
    );
    println!("stroke, blind to where the ball goes, so it hits balls near the area's centre. The");
    println!("learned policy that aims each stroke (the thesis's 10 % → 95 %) is not there yet.");
    drop(stack);
    Ok(())
}
