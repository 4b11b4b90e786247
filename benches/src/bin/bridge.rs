//! What the bridge adds, on the loopback: a policy push's round trip to rallyd directly,
//! through the robot's bridge (`--remote`), and through two bridges (a learner's domain
//! and the robot's), interleaved push by push; an episode report's delivery in its own
//! domain and in another domain through two bridges; and rallyd's loop lateness with a
//! bridge attached (exporting, a remote subscriber and pushes) against without, in
//! alternating rounds. `target/release/bridge [--pushes 1000] [--episodes 10000]
//! [--seconds 60] [--rounds 6] [--json]`

use std::path::Path;
use std::time::{Duration, Instant};

use clap::Parser;
use rally_benches::latencies::{Latencies, histogram};
use rally_benches::rallyd::run_rallyd;
use rally_benches::rounds::Rounds;
use rally_benches::steal::CpuTimes;
use rally_bridge::Remote;
use rally_ipc::messages::{EpisodeReport, PolicyAnswer, PolicyMessage};
use rally_ipc::{Client, Node, services};
use rally_testkit::{BridgeKeys, Domain, Process, free_port, lab_ca, within};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "the latency a bridge adds, and rallyd's loop with one attached")]
struct Args {
    /// Pushes per path.
    #[arg(long, default_value_t = 1000)]
    pushes: usize,
    /// Episode reports published.
    #[arg(long, default_value_t = 10000)]
    episodes: usize,
    /// rallyd's loop, with and without the bridge.
    #[command(flatten)]
    run: Rounds,
}

#[derive(Debug, Serialize)]
struct Report {
    /// A push of an 800-feature policy (the default), to rallyd in real time.
    push_direct: Latencies,
    push_one_bridge: Latencies,
    push_two_bridges: Latencies,
    /// Pushes not answered within 2 s or not accepted, per path.
    push_failed: [u64; 3],
    /// Publication to reception, in the same domain and through two bridges.
    episode_direct: Latencies,
    episode_two_bridges: Latencies,
    /// rallyd's tick lateness, median over rounds of each round's percentile.
    loop_without: Latencies,
    loop_with: Latencies,
    loop_ratio_p99: f64,
    loop_round_p99_us: [Vec<f64>; 2],
    overruns: [u64; 2],
    steal_percent: f64,
}

fn policy_message() -> Box<PolicyMessage> {
    let policy = rally_testkit::fixtures::rff_policy(0.2);
    PolicyMessage::from_policy(&policy).expect("the policy fits a push")
}

/// One push through `client`: its round trip, ns, or why it has none.
fn push(
    client: &Client<PolicyMessage, PolicyAnswer>,
    message: &PolicyMessage,
) -> Result<u64, String> {
    let start = Instant::now();
    let pending = client
        .send_copy(*message)
        .map_err(|e| format!("not sent: {e:?}"))?;
    let answer = within(Duration::from_secs(2), || {
        pending.receive().ok().flatten().map(|a| *a)
    });
    timed(
        start,
        answer.ok_or_else(|| "unanswered within 2 s".to_owned())?,
    )
}

/// The round trip since `start` of an accepted push; a rejected one's reason.
fn timed(start: Instant, answer: PolicyAnswer) -> Result<u64, String> {
    match answer.accepted {
        1 => Ok(start.elapsed().as_nanos() as u64),
        _ => Err(format!("rejected: {}", answer.reason())),
    }
}

/// A learner's domain joined to the robot's (its stack running) by two bridges.
struct Joined {
    robot: Domain,
    learner: Domain,
    _bridges: [Process; 2],
    tls: u16,
}

fn joined(dir: &Path, robot: Domain, topics: &[&'static str]) -> Joined {
    let lab = dir.join("lab");
    let (open, tls) = (free_port(), free_port());
    let learner = Domain::new("bench_learner");
    let robot_bridge = robot.bridge(
        dir,
        &BridgeKeys {
            stack: "wam",
            export: topics,
            accept: &["policy"],
            open_listen: vec![format!("tcp/127.0.0.1:{open}")],
            identity: Some((lab.clone(), "robot")),
            tls_listen: vec![format!("tls/127.0.0.1:{tls}")],
            ..BridgeKeys::default()
        },
    );
    let learner_bridge = learner.bridge(
        dir,
        &BridgeKeys {
            stack: "learner",
            import: topics,
            forward: &["policy"],
            identity: Some((lab, "learner")),
            tls_connect: vec![format!("tls/localhost:{tls}")],
            ..BridgeKeys::default()
        },
    );
    let status = services::BRIDGE_STATUS
        .subscriber(&robot.node())
        .expect("the bridge's status");
    within(Duration::from_secs(20), || {
        let s = status.receive().ok().flatten()?;
        (s.authenticated_peers >= 1).then_some(())
    })
    .expect("the learner's bridge connects to the robot's");
    Joined {
        robot,
        learner,
        _bridges: [robot_bridge, learner_bridge],
        tls,
    }
}

fn main() {
    let args = Args::parse();
    args.run.check("bridge");
    let dir = std::env::temp_dir().join(format!("rally-bridge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder for the lab's certificates");
    lab_ca(&dir.join("lab"), &["robot", "learner"]);
    let cpu = CpuTimes::now();
    let (push_direct, push_one_bridge, push_two_bridges, push_failed) = pushes(&dir, args.pushes);
    let (episode_direct, episode_two_bridges) = episodes(&dir, args.episodes);
    let (without, with, overruns) = loop_with_and_without(&dir, args.run.seconds, args.run.rounds);
    let steal_percent = cpu.steal_percent_since();
    let _ = std::fs::remove_dir_all(&dir);
    let (loop_without, loop_with) = (
        Latencies::over_rounds(&without),
        Latencies::over_rounds(&with),
    );
    let report = Report {
        push_direct,
        push_one_bridge,
        push_two_bridges,
        push_failed,
        episode_direct,
        episode_two_bridges,
        loop_ratio_p99: loop_with.p99_us / loop_without.p99_us.max(1e-3),
        loop_without,
        loop_with,
        loop_round_p99_us: [
            without.iter().map(|l| l.p99_us).collect(),
            with.iter().map(|l| l.p99_us).collect(),
        ],
        overruns,
        steal_percent,
    };
    if args.run.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return;
    }
    println!("{}", Latencies::header());
    for (name, l) in [
        ("push: direct", &report.push_direct),
        ("push: --remote (one bridge)", &report.push_one_bridge),
        ("push: two bridges", &report.push_two_bridges),
        ("episode: same domain", &report.episode_direct),
        ("episode: two bridges", &report.episode_two_bridges),
        ("rallyd loop: no bridge", &report.loop_without),
        ("rallyd loop: bridge attached", &report.loop_with),
    ] {
        println!("{}", l.row(name));
    }
    println!(
        "pushes unanswered or refused: {} direct, {} --remote, {} two bridges",
        report.push_failed[0], report.push_failed[1], report.push_failed[2]
    );
    println!(
        "rallyd p99 with / without the bridge = {:.2} (bar ≤ 1.2); overruns {} / {}; steal {:.1} %",
        report.loop_ratio_p99, report.overruns[1], report.overruns[0], report.steal_percent
    );
}

/// The three paths' round trips, push by push in turn, to rallyd in real time beside
/// the sim.
fn pushes(dir: &Path, n: usize) -> (Latencies, Latencies, Latencies, [u64; 3]) {
    let robot = Domain::new("bench_robot");
    let _sim = robot.start("rally-sim", &["--realtime"]);
    let _rallyd = robot.start("rallyd", &[]);
    std::thread::sleep(Duration::from_millis(500));
    let joined = joined(dir, robot, &["telemetry"]);
    let message = policy_message();
    let direct = services::POLICY
        .client(&joined.robot.node())
        .expect("a client");
    let learner_node: Node = joined.learner.node();
    let through = services::POLICY.client(&learner_node).expect("a client");
    let remote = Remote::connect(
        &format!("tls/localhost:{}", joined.tls),
        "wam",
        Some(&dir.join("lab/learner")),
        Duration::from_secs(10),
    )
    .expect("a session with the robot's bridge");
    let (mut a, mut b, mut c) = (histogram(), histogram(), histogram());
    let mut unanswered = [0u64; 3];
    // The first of each warms the path up (connections, buffers).
    for i in 0..=n {
        let direct_ns = push(&direct, &message);
        let start = Instant::now();
        let answer = remote.ask(&services::POLICY, &*message, Duration::from_secs(2));
        let remote_ns = answer
            .map_err(|e| e.to_string())
            .and_then(|answer| timed(start, answer));
        let bridges_ns = push(&through, &message);
        if i > 0 {
            let paths = [
                (&mut a, direct_ns),
                (&mut b, remote_ns),
                (&mut c, bridges_ns),
            ];
            for (k, (h, ns)) in paths.into_iter().enumerate() {
                match ns {
                    Ok(ns) => {
                        let _ = h.record(ns.max(1));
                    }
                    Err(why) => {
                        unanswered[k] += 1;
                        eprintln!(
                            "push {i} on path {k} (0 direct, 1 --remote, 2 two bridges): {why}"
                        );
                    }
                }
            }
        }
    }
    (
        Latencies::of(&a),
        Latencies::of(&b),
        Latencies::of(&c),
        unanswered,
    )
}

/// Episode reports published here at 200 Hz (this process is the domain's only
/// publisher), received here and in a learner's domain through two bridges.
fn episodes(dir: &Path, n: usize) -> (Latencies, Latencies) {
    let robot = Domain::new("bench_episodes");
    let joined = joined(dir, robot, &["episodes"]);
    let robot_node = joined.robot.node();
    let publisher = services::EPISODES
        .publisher(&robot_node)
        .expect("a publisher");
    let here = services::EPISODES
        .subscriber(&robot_node)
        .expect("a subscriber");
    let learner_node = joined.learner.node();
    let there = services::EPISODES
        .subscriber(&learner_node)
        .expect("a subscriber");
    while there.receive().ok().flatten().is_some() {}
    let (mut direct, mut bridged) = (histogram(), histogram());
    let report = EpisodeReport::empty();
    let period = Duration::from_millis(5);
    let start = Instant::now();
    let mut sent = Vec::with_capacity(n + 100);
    for sequence in 0..(n + 100) as u64 {
        let due = start + period * sequence as u32;
        while Instant::now() < due {
            for (subscriber, histogram) in [(&here, &mut direct), (&there, &mut bridged)] {
                while let Ok(Some(r)) = subscriber.receive() {
                    let at: &Instant = &sent[r.sequence as usize];
                    // The first hundred warm the path up.
                    if r.sequence >= 100 {
                        let _ = histogram.record((at.elapsed().as_nanos() as u64).max(1));
                    }
                }
            }
            std::hint::spin_loop();
        }
        sent.push(Instant::now());
        let _ = publisher.send_copy(EpisodeReport { sequence, ..report });
    }
    let _ = within(Duration::from_secs(2), || {
        while let Ok(Some(r)) = there.receive() {
            let _ = bridged.record((sent[r.sequence as usize].elapsed().as_nanos() as u64).max(1));
        }
        (bridged.len() as usize >= n).then_some(())
    });
    (Latencies::of(&direct), Latencies::of(&bridged))
}

/// rallyd beside the sim in real time, in alternating rounds without and with a bridge
/// exporting its telemetry, episodes and the observations to a learner's bridge that
/// pushes a policy every second.
fn loop_with_and_without(
    dir: &Path,
    seconds: f64,
    rounds: usize,
) -> (Vec<Latencies>, Vec<Latencies>, [u64; 2]) {
    let per_round = seconds / rounds.max(1) as f64;
    let (mut without, mut with, mut overruns) = (Vec::new(), Vec::new(), [0, 0]);
    for _ in 0..rounds {
        let robot = Domain::new("bench_loop");
        let _sim = robot.start("rally-sim", &["--realtime"]);
        let _tracker = robot.start("rally-tracker", &["--source", "sim"]);
        std::thread::sleep(Duration::from_millis(300));
        let run = run_rallyd(&robot, per_round, None);
        without.push(run.lateness);
        overruns[0] += run.overruns;

        let joined = joined(dir, robot, &["telemetry", "episodes", "observations"]);
        let learner_node = joined.learner.node();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let pusher = {
            let (prefix, stop) = (joined.learner.prefix.clone(), stop.clone());
            std::thread::spawn(move || {
                let node = rally_ipc::open_node_with_prefix("pusher", Some(&prefix)).expect("node");
                let client = services::POLICY.client(&node).expect("a client");
                let message = policy_message();
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let _ = push(&client, &message);
                    std::thread::sleep(Duration::from_secs(1));
                }
            })
        };
        let watcher = services::TELEMETRY
            .subscriber(&learner_node)
            .expect("a subscriber");
        let run = run_rallyd(&joined.robot, per_round, None);
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = pusher.join();
        assert!(
            watcher.receive().ok().flatten().is_some(),
            "telemetry crossed"
        );
        with.push(run.lateness);
        overruns[1] += run.overruns;
    }
    (without, with, overruns)
}
