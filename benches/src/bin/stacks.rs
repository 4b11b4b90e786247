//! Many stacks, one learner: `rally learn --online` from 1, 2, 3… simulated stacks in
//! lockstep, each in its own domain behind its own bridge, the learner's bridge pushing
//! to every stack (`remote = "*"`) and bringing every stack's episodes in; a ball thrown
//! in each stack as soon as its arm is back at rest. Episodes per second of wall time and
//! the hit rate of each update, for the same number of episodes whatever the count of
//! stacks. `target/release/stacks [--stacks 1,2,3] [--iterations 3] [--rollouts 20]
//! [--from POLICY] [--json]`

use std::path::PathBuf;
use std::process::Stdio;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use rally_benches::steal::CpuTimes;
use rally_testkit::{BridgeKeys, BridgedStack, Domain, Process, free_port, lab_ca, thrower};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "rally learn --online from many stacks through bridges")]
struct Args {
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    stacks: Vec<usize>,
    #[arg(long, default_value_t = 3)]
    iterations: usize,
    #[arg(long, default_value_t = 20)]
    rollouts: usize,
    /// The policy the learner starts from [default: a fresh one].
    #[arg(long)]
    from: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Run {
    stacks: usize,
    episodes: u64,
    seconds: f64,
    episodes_per_second: f64,
    hit_rate_per_update: serde_json::Value,
    /// Committed episodes each stack played, of any version.
    played: Vec<usize>,
    steal_percent: f64,
}

fn main() {
    let args = Args::parse();
    let dir = std::env::temp_dir().join(format!("rally-stacks-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder");
    let lab = dir.join("lab");
    let most = args.stacks.iter().copied().max().unwrap_or(1);
    let mut names: Vec<String> = (1..=most).map(|i| format!("wam{i}")).collect();
    names.push("learner".into());
    lab_ca(&lab, &names.iter().map(String::as_str).collect::<Vec<_>>());
    let runs: Vec<Run> = args.stacks.iter().map(|&n| run(&args, &dir, n)).collect();
    let _ = std::fs::remove_dir_all(&dir);
    if args.json {
        println!("{}", serde_json::to_string(&runs).expect("serialisable"));
        return;
    }
    println!("stacks  episodes  seconds  episodes/s  hit rate per update  played per stack  steal");
    for r in &runs {
        println!(
            "{:>6} {:>9} {:>8.1} {:>11.2}  {:<20} {:<17} {:>4.1}%",
            r.stacks,
            r.episodes,
            r.seconds,
            r.episodes_per_second,
            r.hit_rate_per_update.to_string(),
            format!("{:?}", r.played),
            r.steal_percent
        );
    }
}

fn run(args: &Args, dir: &std::path::Path, n: usize) -> Run {
    let lab = dir.join("lab");
    let ports: Vec<u16> = (0..n).map(|_| free_port()).collect();
    let robots: Vec<BridgedStack> = ports
        .iter()
        .enumerate()
        .map(|(i, &port)| {
            let name = format!("wam{}", i + 1);
            // Each stack explores with a seed of its own, or all would draw the same θ.
            let keys = format!("[hitting]\nexplore = true\nseed = {}\n", i + 1);
            BridgedStack::start(dir, &lab, &name, port, &keys)
        })
        .collect();
    let learner = Domain::new("stacks_learner");
    let _bridge = learner.bridge(dir, &BridgeKeys::learner_of_every_stack(&lab, &ports));
    for robot in &robots {
        robot.await_peers(1);
    }
    let out = dir.join(format!("online-{n}.json"));
    let (iterations, rollouts) = (args.iterations.to_string(), args.rollouts.to_string());
    let mut learn = vec![
        "learn".to_owned(),
        "--online".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
        "--iterations".into(),
        iterations,
        "--rollouts".into(),
        rollouts,
        "--episode-timeout".into(),
        "60".into(),
        "--json".into(),
        "--quiet".into(),
    ];
    if let Some(from) = &args.from {
        learn.extend(["--from".into(), from.to_string_lossy().into_owned()]);
    }
    let learn: Vec<&str> = learn.iter().map(String::as_str).collect();
    let cpu = CpuTimes::now();
    let started = Instant::now();
    let child = learner
        .command("rally", &learn)
        .stdout(Stdio::piped())
        .spawn()
        .expect("the learner starts");
    let mut learner_process = Process(child);
    let stop = Arc::new(AtomicBool::new(false));
    let throwers: Vec<_> = robots
        .iter()
        .enumerate()
        .map(|(i, r)| thrower(r.domain.prefix.clone(), stop.clone(), 1000 * i as u64))
        .collect();
    while matches!(learner_process.0.try_wait(), Ok(None)) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let seconds = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let played: Vec<usize> = throwers
        .into_iter()
        .map(|t| t.join().map_or(0, |v| v.len()))
        .collect();
    let mut text = String::new();
    if let Some(pipe) = learner_process.0.stdout.as_mut() {
        use std::io::Read as _;
        let _ = pipe.read_to_string(&mut text);
    }
    let summary: serde_json::Value =
        serde_json::from_str(text.trim()).unwrap_or_else(|_| panic!("the learner's JSON: {text}"));
    let episodes = summary["episodes"].as_u64().unwrap_or(0);
    Run {
        stacks: n,
        episodes,
        seconds,
        episodes_per_second: episodes as f64 / seconds,
        hit_rate_per_update: summary["hit_rate_per_update"].clone(),
        played,
        steal_percent: cpu.steal_percent_since(),
    }
}
