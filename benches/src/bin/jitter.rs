//! The loop-timing benchmark: a bare loop that only sleeps to the same absolute 2 ms
//! deadlines the same way rallyd does (what this machine can do), then rallyd itself in
//! real time, each for `--seconds`, under three loads: quiet (a mirroring backend, no
//! sim), with `rally-sim --realtime` as the backend, and with the sim and `rally learn`
//! (both cores busy) beside. Tick-start lateness percentiles and overruns, side by side.
//!
//! The two loops alternate in `--rounds` rounds, and each percentile is the median over
//! rounds of that round's: every start puts a loop at a new phase to the machine's other
//! 2 ms loops (the sim's, the mirror's), whose timer interrupts delay a spin by a
//! microsecond or so when they fall just before its deadline. One long run per loop
//! compares two draws of that phase (p99 0.07 µs in one, 8 µs in the next); the median
//! over rounds compares the loops. The per-round p99s are in the JSON.
//! `target/release/jitter [--seconds 60] [--rounds 6] [--json]`

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Parser;
use rally_benches::latencies::{Latencies, histogram};
use rally_benches::mirror::{Mirror, publish_states};
use rally_benches::rounds::Rounds;
use rally_benches::steal::CpuTimes;
use rally_ipc::messages::DOF;
use rally_program::clock::{monotonic_ns, setup_realtime};
use rally_testkit::Domain;
use rallyd::config::RallydConfig;
use rallyd::pacer::{OwnTimer, Pacer};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "rallyd's loop jitter against a bare loop's, under three loads")]
struct Args {
    /// Each load's rounds, each a bare loop then rallyd.
    #[command(flatten)]
    run: Rounds,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Load {
    Quiet,
    Sim,
    SimAndLearner,
}

impl Load {
    fn name(self) -> &'static str {
        match self {
            Load::Quiet => "quiet",
            Load::Sim => "sim",
            Load::SimAndLearner => "sim+learner",
        }
    }
}

#[derive(Debug, Serialize)]
struct Timing {
    lateness: Latencies,
    overruns: u64,
    /// CPU time the hypervisor took meanwhile, %.
    steal_percent: f64,
    /// Each round's p99, µs (empty for a single round's timing).
    round_p99_us: Vec<f64>,
}

impl Timing {
    /// The rounds together: percentiles are medians over rounds, samples and overruns
    /// sums, the maximum the largest.
    fn over_rounds(rounds: &[Timing]) -> Timing {
        Timing {
            lateness: Latencies::over_rounds(rounds.iter().map(|t| &t.lateness)),
            overruns: rounds.iter().map(|t| t.overruns).sum(),
            steal_percent: rounds.iter().map(|t| t.steal_percent).sum::<f64>()
                / rounds.len().max(1) as f64,
            round_p99_us: rounds.iter().map(|t| t.lateness.p99_us).collect(),
        }
    }
}

#[derive(Debug, Serialize)]
struct Condition {
    load: &'static str,
    bare: Timing,
    rallyd: Timing,
    /// rallyd's p99 over the bare loop's.
    ratio_p99: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    seconds: f64,
    rounds: usize,
    conditions: Vec<Condition>,
    /// Headline figures: with the sim running beside (the demo's load).
    loop_p99_us: f64,
    bare_loop_p99_us: f64,
    loop_overruns: u64,
    bare_loop_overruns: u64,
    /// Ticks per loop and load.
    ticks: u64,
    warnings: Vec<String>,
}

fn main() {
    let Args { run } = Args::parse();
    run.check("jitter");
    let config = RallydConfig::default();
    let period = (config.control.period * 1e9) as u64;
    let mut warnings = Vec::new();
    let conditions: Vec<Condition> = [Load::Quiet, Load::Sim, Load::SimAndLearner]
        .into_iter()
        .map(|load| measure(load, &config, run.seconds, run.rounds, &mut warnings))
        .collect();
    warnings.sort();
    warnings.dedup();
    let sim = &conditions[1];
    let report = Report {
        seconds: run.seconds,
        rounds: run.rounds,
        loop_p99_us: sim.rallyd.lateness.p99_us,
        bare_loop_p99_us: sim.bare.lateness.p99_us,
        loop_overruns: sim.rallyd.overruns,
        bare_loop_overruns: sim.bare.overruns,
        ticks: (run.seconds * 1e9) as u64 / period,
        warnings,
        conditions,
    };
    if run.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return;
    }
    for w in &report.warnings {
        println!("warning: {w}");
    }
    println!(
        "{} s per loop and load in {} rounds, period {} µs; tick-start lateness, µs (percentiles: median over rounds):",
        report.seconds,
        report.rounds,
        period / 1000
    );
    println!("{} {:>9} {:>7}", Latencies::header(), "overruns", "steal");
    for c in &report.conditions {
        for (name, t) in [("bare loop", &c.bare), ("rallyd", &c.rallyd)] {
            let row = t.lateness.row(&format!("{}: {name}", c.load));
            println!("{row} {:>9} {:>6.1}%", t.overruns, t.steal_percent);
        }
    }
    for c in &report.conditions {
        println!("{}: rallyd p99 / bare p99 = {:.2}", c.load, c.ratio_p99);
    }
    println!(
        "with the sim: rallyd p99 {:.1} µs (bar < 100 µs, ≤ 1.2 × bare), overruns {} vs bare {} (of {} ticks)",
        report.loop_p99_us, report.loop_overruns, report.bare_loop_overruns, report.ticks
    );
}

/// The bare loop and then rallyd, `rounds` times, each for `seconds` in all, under `load`.
fn measure(
    load: Load,
    config: &RallydConfig,
    seconds: f64,
    rounds: usize,
    warnings: &mut Vec<String>,
) -> Condition {
    let domain = Domain::new("jitter");
    let period = (config.control.period * 1e9) as u64;
    let stop = Arc::new(AtomicBool::new(false));
    // The backend: the sim, or this process mirroring rallyd's commands.
    let mut rest = [0.0; DOF];
    rest.copy_from_slice(&config.control.rest);
    let mirror = Arc::new(Mutex::new(Mirror::at(rest)));
    let (_sim, backend) = if load == Load::Quiet {
        let (prefix, stop, mirror) = (domain.prefix.clone(), stop.clone(), mirror.clone());
        let thread = std::thread::spawn(move || publish_states(&prefix, period, &stop, &mirror));
        (None, Some(thread))
    } else {
        (Some(domain.start("rally-sim", &["--realtime"])), None)
    };
    let learner_out =
        std::env::temp_dir().join(format!("rally-jitter-{}.json", std::process::id()));
    let _learner = (load == Load::SimAndLearner).then(|| {
        domain.start(
            "rally",
            &[
                "learn",
                "--iterations",
                "1000000",
                "--quiet",
                "--out",
                &learner_out.to_string_lossy(),
            ],
        )
    });
    std::thread::sleep(Duration::from_millis(500));

    let per_round = seconds / rounds as f64;
    let (mut bare, mut rallyd) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        bare.push(bare_loop(config, per_round, warnings));
        rallyd.push(run_rallyd(&domain, per_round, &mirror));
    }
    let (bare, rallyd) = (Timing::over_rounds(&bare), Timing::over_rounds(&rallyd));
    stop.store(true, Ordering::SeqCst);
    if let Some(thread) = backend {
        let _ = thread.join();
    }
    for file in ["json", "checkpoint.json", "curve.csv", "curve.png"] {
        let _ = std::fs::remove_file(learner_out.with_extension(file));
    }
    Condition {
        load: load.name(),
        ratio_p99: rallyd.lateness.p99_us / bare.lateness.p99_us.max(1e-3),
        bare,
        rallyd,
    }
}

/// rallyd's own pacer in a thread with rallyd's real-time set-up, doing nothing else.
fn bare_loop(config: &RallydConfig, seconds: f64, warnings: &mut Vec<String>) -> Timing {
    let realtime = config.realtime.clone();
    let period = (config.control.period * 1e9) as u64;
    let cpu = CpuTimes::now();
    let thread = std::thread::spawn(move || {
        let report = setup_realtime(realtime.fifo_priority, realtime.lock_memory, realtime.cpu);
        let mut pacer = OwnTimer::new(period, realtime.spin_us * 1000);
        let (mut h, mut overruns, never) = (histogram(), 0u64, AtomicBool::new(false));
        let end = monotonic_ns() + (seconds * 1e9) as u64;
        while monotonic_ns() < end {
            let Some(wake) = pacer.wait(&mut || false, &never) else {
                break;
            };
            let _ = h.record(wake.late_ns.unwrap_or(0).max(1));
            overruns += wake.missed;
        }
        (h, overruns, report.warnings)
    });
    let (h, overruns, thread_warnings) = thread.join().expect("the bare loop");
    warnings.extend(thread_warnings);
    Timing {
        lateness: Latencies::of(&h),
        overruns,
        steal_percent: cpu.steal_percent_since(),
        round_p99_us: Vec::new(),
    }
}

/// rallyd in real time for `seconds`; its own lateness histogram, from its telemetry.
/// Commands feed the mirror (ignored when the sim is the backend).
fn run_rallyd(domain: &Domain, seconds: f64, mirror: &Mutex<Mirror>) -> Timing {
    let cpu = CpuTimes::now();
    let run = rally_benches::rallyd::run_rallyd(domain, seconds, Some(mirror));
    Timing {
        lateness: run.lateness,
        overruns: run.overruns,
        steal_percent: cpu.steal_percent_since(),
        round_p99_us: Vec::new(),
    }
}
