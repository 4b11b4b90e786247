//! What `rally view` costs rallyd: the real-time stack (rally-sim --realtime, the sim
//! tracker, rallyd on its 500 Hz timer) with a ball thrown every 1.5 s, without and then
//! with `rally-view --save` attached, alternating in `--rounds` rounds of `--seconds`
//! each. rallyd's own telemetry gives the figures: tick-start lateness percentiles,
//! overruns and the commit's p99 over the round (each round is a fresh rallyd).
//! `target/release/view-cost [--seconds 30] [--rounds 3] [--json]`

use std::time::{Duration, Instant};

use clap::Parser;
use rally_benches::latencies;
use rally_benches::steal::CpuTimes;
use rally_ipc::messages::Telemetry;
use rally_ipc::services;
use rally_testkit::{Domain, launch};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "rallyd's loop jitter and commit latency with and without rally view")]
struct Args {
    /// How long each condition runs per round, s.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// One round of one condition: rallyd's last telemetry of it.
#[derive(Debug, Serialize)]
struct Round {
    view: bool,
    jitter_p50_us: f64,
    jitter_p99_us: f64,
    jitter_p999_us: f64,
    overruns: u64,
    commit_p99_us: f64,
    episodes: u64,
    steal_percent: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    seconds: f64,
    rounds: Vec<Round>,
    /// Medians over rounds, with the view over without.
    jitter_p99_ratio: f64,
    commit_p99_ratio: f64,
}

fn main() {
    let args = Args::parse();
    if args.rounds == 0 || args.seconds.is_nan() || args.seconds <= 5.0 {
        eprintln!("view-cost: --rounds must be at least 1 and --seconds above 5");
        std::process::exit(2);
    }
    let rounds: Vec<Round> = (0..args.rounds)
        .flat_map(|_| [false, true])
        .map(|view| round(view, args.seconds))
        .collect();
    let median = |view: bool, f: fn(&Round) -> f64| {
        latencies::median(rounds.iter().filter(|r| r.view == view).map(f).collect())
    };
    let ratio = |f: fn(&Round) -> f64| median(true, f) / median(false, f);
    let report = Report {
        seconds: args.seconds,
        jitter_p99_ratio: ratio(|r| r.jitter_p99_us),
        commit_p99_ratio: ratio(|r| r.commit_p99_us),
        rounds,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return;
    }
    println!(
        "{} s per condition and round; rallyd's telemetry (tick-start lateness and the commit, µs):",
        report.seconds
    );
    println!(
        "{:<8} {:>8} {:>8} {:>8} {:>9} {:>11} {:>9} {:>6}",
        "view", "p50", "p99", "p99.9", "overruns", "commit p99", "episodes", "steal"
    );
    for r in &report.rounds {
        println!(
            "{:<8} {:>8.1} {:>8.1} {:>8.1} {:>9} {:>11.0} {:>9} {:>5.1}%",
            if r.view { "with" } else { "without" },
            r.jitter_p50_us,
            r.jitter_p99_us,
            r.jitter_p999_us,
            r.overruns,
            r.commit_p99_us,
            r.episodes,
            r.steal_percent
        );
    }
    println!(
        "with the view / without (medians over rounds): jitter p99 × {:.2}, commit p99 × {:.2}",
        report.jitter_p99_ratio, report.commit_p99_ratio
    );
}

fn round(view: bool, seconds: f64) -> Round {
    let domain = Domain::new(if view {
        "view_cost_with"
    } else {
        "view_cost_without"
    });
    let rrd = std::env::temp_dir().join(format!("{}view-cost.rrd", domain.prefix));
    let rrd_arg = rrd.to_string_lossy().into_owned();
    let _view = view.then(|| domain.start("rally-view", &["--save", &rrd_arg]));
    let _sim = domain.start("rally-sim", &["--realtime"]);
    let _rallyd = domain.start("rallyd", &[]);
    let _tracker = domain.tracker();
    let node = domain.node();
    let telemetry = services::TELEMETRY.subscriber(&node).expect("telemetry");
    std::thread::sleep(Duration::from_secs(1));
    let cpu = CpuTimes::now();
    let started = Instant::now();
    let mut last: Option<Telemetry> = None;
    let mut ball = 0;
    while started.elapsed().as_secs_f64() < seconds {
        if started.elapsed().as_secs_f64() > 1.5 * ball as f64 {
            launch(&node, [0.0, 1.1], 100 + ball);
            ball += 1;
        }
        while let Ok(Some(t)) = telemetry.receive() {
            last = Some(*t);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let steal_percent = cpu.steal_percent_since();
    let _ = std::fs::remove_file(&rrd);
    let t = last.expect("rallyd's telemetry");
    Round {
        view,
        jitter_p50_us: t.jitter_p50_us,
        jitter_p99_us: t.jitter_p99_us,
        jitter_p999_us: t.jitter_p999_us,
        overruns: t.overruns,
        commit_p99_us: t.commit_p99_us,
        episodes: t.episodes,
        steal_percent,
    }
}
