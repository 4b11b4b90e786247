//! rallyd in real time for a while, its own tick-lateness percentiles read from its last
//! telemetry: what the loop-timing benchmarks compare.

use std::sync::Mutex;
use std::time::Duration;

use rally_ipc::{open_node_with_prefix, services};
use rally_program::clock::monotonic_ns;
use rally_testkit::{Domain, Process};

use crate::latencies::Latencies;
use crate::mirror::Mirror;

/// What rallyd's telemetry said of its loop at the end of a run.
#[derive(Clone, Copy, Debug)]
pub struct LoopTiming {
    pub lateness: Latencies,
    pub overruns: u64,
}

/// rallyd (real time, default config) in `domain` for `seconds`; its commands feed
/// `mirror` when this process is the backend.
pub fn run_rallyd(domain: &Domain, seconds: f64, mirror: Option<&Mutex<Mirror>>) -> LoopTiming {
    let node = open_node_with_prefix("bench", Some(&domain.prefix)).expect("a node");
    let telemetry = services::TELEMETRY
        .subscriber(&node)
        .expect("a telemetry subscriber");
    let commands = services::JOINT_COMMAND
        .subscriber(&node)
        .expect("a command subscriber");
    let rallyd: Process = domain.start("rallyd", &[]);
    let end = monotonic_ns() + (seconds * 1e9) as u64;
    let mut last = None;
    while monotonic_ns() < end {
        while let Ok(Some(c)) = commands.receive() {
            if let Some(Ok(mut m)) = mirror.map(Mutex::lock) {
                m.follow(&c);
            }
        }
        while let Ok(Some(t)) = telemetry.receive() {
            last = Some(*t);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    drop(rallyd);
    let t = last.expect("rallyd's telemetry");
    LoopTiming {
        lateness: Latencies {
            samples: t.ticks,
            p50_us: t.jitter_p50_us,
            p99_us: t.jitter_p99_us,
            p999_us: t.jitter_p999_us,
            max_us: t.jitter_max_us,
        },
        overruns: t.overruns,
    }
}
