//! The loop-timing benchmark: with `rally-sim --realtime` running beside it, first a bare
//! loop that only sleeps to the same absolute 2 ms deadlines the same way rallyd does
//! (what this machine can do), then rallyd itself in real time, each for `--seconds`;
//! tick-start lateness percentiles and overruns of both, side by side.
//! `cargo run --release -p rally-benches --bin jitter -- --seconds 60`

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use hdrhistogram::Histogram;
use rally_core::ipc::messages::Telemetry;
use rally_core::ipc::{PREFIX_VARIABLE, open_node_with_prefix, pub_sub, remove_domain, services};
use rallyd::clock::{monotonic_ns, setup_realtime, sleep_until};
use rallyd::config::RallydConfig;

struct Process(Child);

impl Drop for Process {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
        let _ = self.0.wait();
    }
}

fn main() {
    let seconds: f64 = std::env::args()
        .skip_while(|a| a != "--seconds")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let here = std::env::current_exe().expect("the benchmark's path");
    let bin = |name: &str| here.with_file_name(name);
    for name in ["rally-sim", "rallyd"] {
        assert!(
            bin(name).exists(),
            "{} is missing: cargo build --release --workspace",
            bin(name).display()
        );
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let prefix = format!("rally_jitter_{}_", std::process::id());
    let spawn = |name: &str, args: &[&str]| {
        Process(
            Command::new(bin(name))
                .current_dir(&root)
                .args(args)
                .env(PREFIX_VARIABLE, &prefix)
                .stderr(Stdio::null())
                .spawn()
                .expect("starts"),
        )
    };
    let config = RallydConfig::default();
    let period = (config.control.period * 1e9) as u64;
    let spin = config.realtime.spin_us * 1000;
    let sim = spawn("rally-sim", &["--realtime"]);
    std::thread::sleep(Duration::from_millis(500));

    // The bare loop, in its own thread with rallyd's real-time set-up.
    let bare = std::thread::spawn(move || {
        let report = setup_realtime(
            config.realtime.fifo_priority,
            config.realtime.lock_memory,
            config.realtime.cpu,
        );
        let mut histogram =
            Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3).expect("a histogram");
        let (mut deadline, mut overruns) = (monotonic_ns() + period, 0u64);
        let end = monotonic_ns() + (seconds * 1e9) as u64;
        while deadline < end {
            let late = sleep_until(deadline, spin);
            let _ = histogram.record(late.max(1));
            deadline += period;
            let now = monotonic_ns();
            if now > deadline {
                let missed = (now - deadline) / period + 1;
                overruns += missed;
                deadline += missed * period;
            }
        }
        (histogram, overruns, report.warnings)
    });
    let (histogram, bare_overruns, warnings) = bare.join().expect("the bare loop");
    for w in &warnings {
        println!("warning: {w}");
    }
    let rallyd = spawn("rallyd", &[]);
    let node = open_node_with_prefix("jitter", Some(&prefix)).expect("a node");
    let telemetry = pub_sub::<Telemetry>(&node, services::TELEMETRY, 1)
        .expect("telemetry")
        .subscriber_builder()
        .create()
        .expect("a subscriber");
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let mut last = None;
    while let Some(t) = telemetry.receive().expect("telemetry") {
        last = Some(*t);
    }
    drop(rallyd);
    drop(sim);
    let _ = remove_domain(&prefix);
    let t = last.expect("rallyd's telemetry");
    let q = |p: f64| histogram.value_at_quantile(p) as f64 / 1e3;
    let ticks = (seconds * 1e9) as u64 / period;
    println!(
        "{seconds} s each, period {} µs, sim running beside; tick-start lateness, µs:",
        period / 1000
    );
    println!(
        "{:<10} {:>8} {:>8} {:>8} {:>9} {:>10}",
        "", "p50", "p99", "p99.9", "max", "overruns"
    );
    println!(
        "{:<10} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>10}",
        "bare loop",
        q(0.5),
        q(0.99),
        q(0.999),
        histogram.max() as f64 / 1e3,
        bare_overruns
    );
    println!(
        "{:<10} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>10}",
        "rallyd", t.jitter_p50_us, t.jitter_p99_us, t.jitter_p999_us, t.jitter_max_us, t.overruns
    );
    println!(
        "rallyd p99 / bare p99 = {:.2} (bar ≤ 1.2, and p99 < 100 µs); overruns {} vs bare {} + {:.0} (0.05 % of {} ticks)",
        t.jitter_p99_us / q(0.99).max(1e-3),
        t.overruns,
        bare_overruns,
        0.0005 * ticks as f64,
        ticks
    );
}
