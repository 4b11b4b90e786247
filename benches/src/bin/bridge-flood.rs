//! A flood at the bridge's authenticated door: one authenticated peer pushes `--pushes`
//! policies of 800 features (~220 KB each) from `--threads` threads at once, as fast as
//! it is answered, while another authenticated peer pushes once every 100 ms. The bridge
//! must stay up, and the other peer must be served: every one of its pushes answered by
//! rallyd. `target/release/bridge-flood [--pushes 10000] [--threads 8] [--json]`

use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Parser;
use rally_bridge::Remote;
use rally_ipc::messages::PolicyMessage;
use rally_ipc::services;
use rally_testkit::{BridgeKeys, Domain, free_port, lab_ca, within};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "a flood of authenticated pushes at a bridge, and another peer beside it")]
struct Args {
    /// Pushes the flooding peer makes.
    #[arg(long, default_value_t = 10_000)]
    pushes: u64,
    /// Its threads pushing at once.
    #[arg(long, default_value_t = 8)]
    threads: usize,
    #[arg(long)]
    json: bool,
}

/// How each push ended.
#[derive(Debug, Default, Serialize)]
struct Outcomes {
    accepted: u64,
    /// Answered, refused: the bridge is busy with this peer's others.
    busy: u64,
    /// Answered, rejected by rallyd for another reason.
    rejected: u64,
    /// No answer, or an error.
    failed: u64,
    /// Its round trips, ms: median and worst.
    median_ms: f64,
    max_ms: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    flooder: Outcomes,
    other: Outcomes,
    seconds: f64,
    /// Whether the bridge was still running at the end.
    bridge_alive: bool,
}

fn main() {
    let args = Args::parse();
    let dir = std::env::temp_dir().join(format!("rally-flood-{}", std::process::id()));
    let lab = dir.join("lab");
    lab_ca(&lab, &["robot", "flooder", "operator"]);
    let robot = Domain::new("flood_robot");
    let _rallyd = robot.start("rallyd", &[]);
    let tls = free_port();
    let mut bridge = robot.bridge(
        &dir,
        &BridgeKeys {
            stack: "wam",
            accept: &["policy"],
            identity: Some((lab.clone(), "robot")),
            tls_listen: vec![format!("tls/127.0.0.1:{tls}")],
            ..BridgeKeys::default()
        },
    );
    let endpoint = format!("tls/localhost:{tls}");
    let connect = |name: &str| {
        within(Duration::from_secs(20), || {
            Remote::connect(
                &endpoint,
                "wam",
                Some(&lab.join(name)),
                Duration::from_secs(2),
            )
            .ok()
        })
        .expect("a session at the authenticated door")
    };
    let (flooder, other) = (Arc::new(connect("flooder")), connect("operator"));
    let policy = rally_testkit::fixtures::rff_policy(0.2);
    let message: Arc<PolicyMessage> =
        Arc::from(PolicyMessage::from_policy(&policy).expect("the policy fits a push"));
    let started = Instant::now();
    let (flooded, other_outcomes) = flood(&args, flooder, other, message);
    let report = Report {
        flooder: summarise(&flooded),
        other: summarise(&other_outcomes),
        seconds: started.elapsed().as_secs_f64(),
        bridge_alive: matches!(bridge.0.try_wait(), Ok(None)),
    };
    let _ = std::fs::remove_dir_all(&dir);
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
    } else {
        print(&args, &report);
    }
}

/// `args.pushes` pushes from `flooder` on `args.threads` threads while `other` pushes
/// once every 100 ms until they are done: each one's outcomes.
fn flood(
    args: &Args,
    flooder: Arc<Remote>,
    other: Remote,
    message: Arc<PolicyMessage>,
) -> (Vec<Outcome>, Vec<Outcome>) {
    let done = Arc::new(AtomicBool::new(false));
    let left = Arc::new(AtomicI64::new(args.pushes as i64));
    let floods: Vec<_> = (0..args.threads)
        .map(|_| {
            let (flooder, message, left) = (flooder.clone(), message.clone(), left.clone());
            std::thread::spawn(move || {
                let mut outcomes = Vec::new();
                while left.fetch_sub(1, Ordering::Relaxed) > 0 {
                    outcomes.push(push(&flooder, &message));
                }
                outcomes
            })
        })
        .collect();
    let outcomes = Arc::new(Mutex::new(Vec::new()));
    let others = {
        let (done, sink) = (done.clone(), outcomes.clone());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                let outcome = push(&other, &message);
                if let Ok(mut all) = sink.lock() {
                    all.push(outcome);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let flooded: Vec<Outcome> = floods
        .into_iter()
        .flat_map(|t| t.join().unwrap_or_default())
        .collect();
    done.store(true, Ordering::Relaxed);
    let _ = others.join();
    let other_outcomes = outcomes.lock().map(|o| o.clone()).unwrap_or_default();
    (flooded, other_outcomes)
}

fn print(args: &Args, report: &Report) {
    println!(
        "{} pushes from one peer on {} threads in {:.1} s; the bridge {}",
        args.pushes,
        args.threads,
        report.seconds,
        if report.bridge_alive {
            "stayed up"
        } else {
            "DIED"
        }
    );
    for (who, o) in [
        ("flooding peer", &report.flooder),
        ("other peer", &report.other),
    ] {
        println!(
            "{who}: {} accepted, {} told busy, {} rejected, {} failed; round trip median {:.1} ms, max {:.1} ms",
            o.accepted, o.busy, o.rejected, o.failed, o.median_ms, o.max_ms
        );
    }
}

/// A push's end: accepted, busy, rejected or failed, and its round trip.
#[derive(Clone, Copy, Debug)]
enum Outcome {
    Accepted(f64),
    Busy(f64),
    Rejected(f64),
    Failed,
}

fn push(remote: &Remote, message: &PolicyMessage) -> Outcome {
    let start = Instant::now();
    let answer = remote.ask(&services::POLICY, message, Duration::from_secs(5));
    let ms = start.elapsed().as_secs_f64() * 1e3;
    match answer {
        Ok(a) if a.is_accepted() => Outcome::Accepted(ms),
        Ok(a) if a.reason().contains("busy") => Outcome::Busy(ms),
        Ok(_) => Outcome::Rejected(ms),
        Err(_) => Outcome::Failed,
    }
}

fn summarise(outcomes: &[Outcome]) -> Outcomes {
    let mut summary = Outcomes::default();
    let mut times = Vec::new();
    for outcome in outcomes {
        match *outcome {
            Outcome::Accepted(ms) => {
                summary.accepted += 1;
                times.push(ms);
            }
            Outcome::Busy(ms) => {
                summary.busy += 1;
                times.push(ms);
            }
            Outcome::Rejected(ms) => {
                summary.rejected += 1;
                times.push(ms);
            }
            Outcome::Failed => summary.failed += 1,
        }
    }
    times.sort_by(f64::total_cmp);
    summary.median_ms = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    summary.max_ms = times.last().copied().unwrap_or(f64::NAN);
    summary
}
