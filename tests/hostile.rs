//! rallyd against backends and trackers that misbehave: real processes (`rally-hostile`,
//! rally-sim, a second rallyd) in this test's own iceoryx2 domain. Each misbehaviour is
//! dropped and counted, or a fault that says why; none is a panic, none blinds rallyd.

use std::time::{Duration, Instant};

use rally_ipc::messages::{
    DROP_REASONS, DropReason, EpisodeReport, JointCommand, Telemetry, faults,
};
use rally_ipc::{Node, Subscriber, services};
use rally_testkit::{Domain, Process};

/// Everything rallyd says while a test runs.
struct Watch {
    telemetry: Subscriber<Telemetry>,
    commands: Subscriber<JointCommand>,
    episodes: Subscriber<EpisodeReport>,
    seen: Vec<Telemetry>,
    sent: Vec<JointCommand>,
    reports: Vec<EpisodeReport>,
    /// The node the subscribers are ports of: dropped after them (fields drop in order)
    /// and before the test's domain, which removes its shared memory only once no node
    /// of it lives.
    _node: Node,
}

impl Watch {
    /// The reports of balls rallyd swung at.
    /// The balls rallyd swung at: committed, whether the swing ran out or — on a busy
    /// machine that stalls the backend past the watchdog — a fault cut it short.
    fn swings(&self) -> usize {
        self.reports.iter().filter(|r| r.is_committed()).count()
    }

    fn new(domain: &Domain) -> Self {
        let node = domain.node();
        Self {
            telemetry: services::TELEMETRY.subscriber(&node).unwrap(),
            commands: services::JOINT_COMMAND.subscriber(&node).unwrap(),
            episodes: services::EPISODES.subscriber(&node).unwrap(),
            seen: Vec::new(),
            sent: Vec::new(),
            reports: Vec::new(),
            _node: node,
        }
    }

    /// Gathers for `duration`, or until `done` holds for a telemetry message.
    fn until(
        &mut self,
        duration: Duration,
        done: impl Fn(&Telemetry) -> bool,
    ) -> Option<Telemetry> {
        let start = Instant::now();
        while start.elapsed() < duration {
            while let Ok(Some(c)) = self.commands.receive() {
                self.sent.push(*c);
            }
            while let Ok(Some(r)) = self.episodes.receive() {
                self.reports.push(*r);
            }
            while let Ok(Some(t)) = self.telemetry.receive() {
                let t = *t;
                self.seen.push(t);
                if done(&t) {
                    return Some(t);
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        None
    }

    fn gather(&mut self, duration: Duration) {
        self.until(duration, |_| false);
    }

    fn last(&self) -> Telemetry {
        *self.seen.last().expect("telemetry")
    }

    fn every_command_finite(&self) -> bool {
        self.sent
            .iter()
            .all(|c| c.q.iter().chain(&c.qd).chain(&c.qdd).all(|v| v.is_finite()))
    }
}

fn hostile(domain: &Domain, args: &[&str]) -> Process {
    domain.start("rally-hostile", args)
}

/// rallyd on its own timer (the real-time loop a robot runs). Its watchdog waits 100 ms
/// for states, not 20: a busy two-core machine stalls processes for tens of ms, and these
/// tests are about what rallyd drops, not about the watchdog (tests/faults.rs is).
fn rallyd(domain: &Domain, args: &[&str]) -> Process {
    let config = domain.rallyd_config("[control]\nstate_timeout = 0.1\n");
    let args: Vec<&str> = ["--config", config.as_str()]
        .into_iter()
        .chain(args.iter().copied())
        .collect();
    domain.start("rallyd", &args)
}

#[test]
fn a_nan_joint_state_is_dropped_and_counted_and_never_reaches_a_command() {
    let _serial = Domain::timing();
    let domain = Domain::new("nan_state");
    let mut watch = Watch::new(&domain);
    // One NaN state at 1 s: dropped, the next one 2 ms later carries on.
    let _backend = hostile(
        &domain,
        &["--seconds", "3", "--fault", "nan", "--at", "1.0"],
    );
    let _rallyd = rallyd(&domain, &[]);
    watch.gather(Duration::from_millis(2500));
    let t = watch.last();
    assert_eq!(t.dropped_states[DropReason::NonFinite as usize], 1, "{t:?}");
    assert!(watch.every_command_finite());
}

#[test]
fn a_stream_of_nan_joint_states_is_a_stale_fault_that_recovers_on_the_last_good_posture() {
    let _serial = Domain::timing();
    let domain = Domain::new("nan_stream");
    let mut watch = Watch::new(&domain);
    // 100 NaN states in a row (200 ms) from 1 s: the states go stale.
    let _backend = hostile(
        &domain,
        &[
            "--seconds",
            "4",
            "--fault",
            "nan",
            "--at",
            "1.0",
            "--count",
            "100",
        ],
    );
    let _rallyd = rallyd(&domain, &[]);
    let stale = watch.until(Duration::from_secs(3), |t| {
        t.faults & faults::BACKEND_STALE != 0
            && t.dropped_states[DropReason::NonFinite as usize] > 0
    });
    assert!(stale.is_some(), "200 ms of NaN states: stale");
    let recovered = watch.until(Duration::from_secs(3), |t| t.faults == 0);
    assert!(recovered.is_some(), "finite states again: recovered");
    assert!(watch.every_command_finite(), "no NaN command, ever");
    assert_eq!(
        watch.last().dropped_states[DropReason::NonFinite as usize],
        100
    );
}

#[test]
fn states_from_the_future_the_past_and_zero_are_dropped_and_the_backend_keeps_accepting() {
    let _serial = Domain::timing();
    let faults = [
        ("future", DropReason::FromTheFuture),
        ("backwards", DropReason::OutOfOrder),
        ("zero", DropReason::OutOfOrder),
        ("huge", DropReason::OutOfBounds),
    ];
    // Four stacks at once, each in its own domain: one wait of 4.7 s, not four.
    let runs: Vec<_> = std::thread::scope(|scope| {
        let stacks: Vec<_> = faults
            .iter()
            .map(|(fault, _)| scope.spawn(|| with_a_bad_state(fault)))
            .collect();
        stacks
            .into_iter()
            .map(|stack| stack.join().expect("a stack ran"))
            .collect()
    });
    for ((fault, reason), (t, swings, reports)) in faults.into_iter().zip(runs) {
        assert_eq!(t.dropped_states[reason as usize], 1, "{fault}: {t:?}");
        assert_eq!(
            t.backend_rejections, 0,
            "{fault}: the backend never refused a command"
        );
        assert!(swings >= 1, "{fault}: rallyd still swings: {reports:?}");
    }
}

#[test]
fn a_state_sent_late_does_not_make_the_prompt_ones_after_it_look_early() {
    let _serial = Domain::timing();
    let (t, swings, reports) = with_a_bad_state("late");
    assert_eq!(t.dropped_states, [0; DROP_REASONS], "{t:?}");
    assert_eq!(t.faults, 0, "{t:?}");
    assert!(swings >= 1, "rallyd swings: {reports:?}");
}

/// rallyd against a backend that sends one state with `fault` 1 s in and throws a ball
/// every 2 s: its last telemetry, swings and episode reports over 4.7 s.
fn with_a_bad_state(fault: &str) -> (Telemetry, usize, Vec<EpisodeReport>) {
    let domain = Domain::new(&format!("state_{fault}"));
    let mut watch = Watch::new(&domain);
    let args = [
        "--seconds",
        "5",
        "--fault",
        fault,
        "--at",
        "1.0",
        "--balls",
        "2.0",
    ];
    let _backend = hostile(&domain, &args);
    let _rallyd = rallyd(&domain, &[]);
    watch.gather(Duration::from_millis(4700));
    (watch.last(), watch.swings(), watch.reports)
}

#[test]
fn an_observation_from_the_future_does_not_blind_rallyd() {
    let _serial = Domain::timing();
    let domain = Domain::new("future_observation");
    let mut watch = Watch::new(&domain);
    // Balls every 3 s (a swing and its retract take 2.2 s); the second one's first
    // observation stamped 1000 s ahead.
    let _backend = hostile(
        &domain,
        &["--seconds", "8", "--balls", "3.0", "--future-observation"],
    );
    let _rallyd = rallyd(&domain, &[]);
    watch.gather(Duration::from_millis(7700));
    let t = watch.last();
    assert_eq!(
        t.dropped_observations[DropReason::FromTheFuture as usize],
        1,
        "{t:?}"
    );
    let swings = watch.swings();
    assert!(
        swings >= 2,
        "the ball after the future observation swung at too: {:?}",
        watch.reports
    );
}

#[test]
fn a_backend_that_rejects_commands_faults_rallyd_within_50_ms_and_says_why() {
    let _serial = Domain::timing();
    let domain = Domain::new("rejecting");
    let mut watch = Watch::new(&domain);
    // From 1 s on (its clock) every tracking command is rejected as out of range.
    let _backend = hostile(
        &domain,
        &["--seconds", "4", "--fault", "reject", "--at", "1.0"],
    );
    let _rallyd = rallyd(&domain, &[]);
    let fault = watch
        .until(Duration::from_secs(3), |t| {
            t.faults & faults::COMMANDS_REJECTED != 0
        })
        .expect("a rejections fault");
    // Telemetry at the fault carries the backend's clock: the time since rejecting began.
    let after = fault.timestamp_ns as f64 * 1e-9 - 1.0;
    assert!(
        after <= 0.05,
        "faulted {after} s after the rejections began"
    );
    let status = domain.rally(&["status", "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert!(
        json["faults"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "commands_rejected"),
        "{json}"
    );
    assert_eq!(json["backend"]["rejection"], "out_of_range", "{json}");
    eprintln!("rejections fault {:.1} ms after they began", after * 1e3);
}

#[test]
fn a_foreign_command_with_the_last_sequence_is_a_fault_that_says_why() {
    let _serial = Domain::timing();
    let domain = Domain::new("foreign");
    let mut watch = Watch::new(&domain);
    let _sim = domain.start("rally-sim", &["--realtime"]);
    std::thread::sleep(Duration::from_millis(300));
    // Before rallyd: a command with sequence u64::MAX, which the sim accepts.
    let mut foreign = hostile(&domain, &["--foreign-command"]);
    assert!(
        foreign
            .exited_within(Duration::from_secs(10))
            .is_some_and(|s| s.success())
    );
    let _rallyd = rallyd(&domain, &[]);
    let fault = watch
        .until(Duration::from_secs(3), |t| {
            t.faults & faults::FOREIGN_COMMANDS != 0
        })
        .expect("a foreign-commands fault");
    assert_eq!(fault.accepted_sequence, u64::MAX);
    let status = domain.rally(&["status", "--json"]);
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("foreign_commands"), "{text}");
}

#[test]
fn a_second_rallyd_refuses_to_start_naming_the_first_and_a_killed_ones_lock_is_no_obstacle() {
    let _serial = Domain::timing();
    let domain = Domain::new("second_rallyd");
    let mut watch = Watch::new(&domain);
    let _sim = domain.sim();
    let mut first = domain.rallyd(&[]);
    watch
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("the first runs");
    let second = domain
        .command("rallyd", &["--lockstep"])
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(1));
    let said = String::from_utf8_lossy(&second.stderr);
    assert!(said.contains(&format!("pid {}", first.0.id())), "{said}");
    first.kill();
    let _third = domain.rallyd(&[]);
    watch.seen.clear();
    watch
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("a rallyd after one killed with SIGKILL runs");
}

/// A process that created `rally/backend/command` first, with room for two publishers,
/// could command the arm beside rallyd: rallyd refuses to start on it, saying which
/// setting is not the contract's and who is on the service — and so does the backend.
#[test]
fn a_squatted_command_service_is_refused_naming_the_squatter() {
    use rally_ipc::iceoryx2::prelude::ServiceName;
    let domain = Domain::new("squatter");
    let squatter = rally_ipc::open_node_with_prefix("squatter", Some(&domain.prefix)).unwrap();
    let name: ServiceName = services::JOINT_COMMAND.name.try_into().unwrap();
    let _service = squatter
        .service_builder(&name)
        .publish_subscribe::<JointCommand>()
        .max_publishers(2)
        .max_subscribers(16)
        .history_size(0)
        .subscriber_max_buffer_size(64)
        .enable_safe_overflow(true)
        .create()
        .unwrap();
    for program in ["rallyd", "rally-sim"] {
        let output = domain
            .command(program, &["--lockstep"])
            .stderr(std::process::Stdio::piped())
            .output()
            .unwrap();
        assert!(
            !output.status.success(),
            "{program} ran beside the squatter"
        );
        let said = String::from_utf8_lossy(&output.stderr);
        assert!(
            said.contains("rally/backend/command")
                && said.contains("publishers 2, not 1")
                && said.contains(&format!("squatter pid {}", std::process::id())),
            "{program}: {said}"
        );
    }
}

#[test]
fn a_second_backend_cannot_publish_states() {
    let _serial = Domain::timing();
    let domain = Domain::new("second_backend");
    let mut watch = Watch::new(&domain);
    let _sim = domain.start("rally-sim", &["--realtime"]);
    let _rallyd = rallyd(&domain, &[]);
    watch
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("rallyd runs");
    let mut second = hostile(&domain, &["--seconds", "2"]);
    let status = second
        .exited_within(Duration::from_secs(5))
        .expect("it gives up");
    assert!(
        !status.success(),
        "the second backend is refused its state publisher"
    );
    watch.gather(Duration::from_millis(500));
    assert_eq!(watch.last().faults, 0, "the first backend drives on");
}

#[test]
fn an_outlier_flood_is_cut_to_the_budget_and_does_not_starve_the_loop() {
    let _serial = Domain::timing();
    // The same backend without the flood, in the same run: CPU time on a shared
    // two-core machine is only comparable within one run.
    let (quiet_cpu, _, _) = rallyd_against(&Domain::new("flood_quiet"), &[]);
    let (cpu, t, ticks) = rallyd_against(&Domain::new("flood"), &["--flood", "10000"]);
    assert!(
        t.dropped_observations[DropReason::OverBudget as usize] > 10_000,
        "{t:?}"
    );
    assert_eq!(t.faults, 0, "the backend kept its commands coming: {t:?}");
    eprintln!(
        "flood: rallyd at {:.0} % of a core ({:.0} % without it), {} overruns, {ticks} ticks in 4 s",
        100.0 * cpu,
        100.0 * quiet_cpu,
        t.overruns
    );
    assert!(
        cpu < quiet_cpu + 0.15,
        "rallyd at {:.0} % of a core under the flood, {:.0} % without",
        100.0 * cpu,
        100.0 * quiet_cpu
    );
}

/// rallyd against a hostile backend throwing a ball every 1.5 s (and `extra`): its CPU
/// share over 4 s after a second's start, its last telemetry, and its ticks in the 4 s.
fn rallyd_against(domain: &Domain, extra: &[&str]) -> (f64, Telemetry, u64) {
    let mut watch = Watch::new(domain);
    let args: Vec<&str> = ["--seconds", "6", "--balls", "1.5"]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
    let _backend = hostile(domain, &args);
    let rallyd = rallyd(domain, &[]);
    watch.gather(Duration::from_millis(1000));
    let (cpu_before, at) = (cpu_seconds(rallyd.0.id()), Instant::now());
    let ticks_before = watch.last().ticks;
    watch.gather(Duration::from_secs(4));
    let cpu = (cpu_seconds(rallyd.0.id()) - cpu_before) / at.elapsed().as_secs_f64();
    let t = watch.last();
    (cpu, t, t.ticks - ticks_before)
}

#[test]
fn sigterm_ends_a_long_sleep_at_once_without_spinning() {
    let _serial = Domain::timing();
    let domain = Domain::new("long_sleep");
    let config = domain.rallyd_config("[control]\nperiod = 0.1\nstate_timeout = 0.5\n");
    let _backend = hostile(&domain, &["--seconds", "10"]);
    let mut rallyd = domain.start("rallyd", &["--config", &config]);
    std::thread::sleep(Duration::from_millis(1500));
    let (cpu_before, at) = (cpu_seconds(rallyd.0.id()), Instant::now());
    std::thread::sleep(Duration::from_millis(1000));
    let cpu = (cpu_seconds(rallyd.0.id()) - cpu_before) / at.elapsed().as_secs_f64();
    assert!(
        cpu < 0.1,
        "sleeping 100 ms periods at {:.0} % of a core",
        100.0 * cpu
    );
    let (status, took) = rallyd.terminate();
    assert!(status.success(), "{status}");
    assert!(took < Duration::from_millis(300), "SIGTERM took {took:?}");
}

/// User and system CPU time of process `pid`, s.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks: f64 = fields.get(11..13).map_or(0.0, |f| {
        f.iter().filter_map(|v| v.parse::<f64>().ok()).sum()
    });
    // SAFETY: sysconf with a valid name.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

#[test]
fn after_kill_nine_mid_swing_a_restarted_rallyd_drives_the_arm_at_its_first_command() {
    let _serial = Domain::timing();
    let domain = Domain::new("kill_mid_swing");
    let node = domain.node();
    let states = services::JOINT_STATE.subscriber(&node).unwrap();
    let mut watch = Watch::new(&domain);
    let mut stack = domain.stack();
    rally_testkit::launch(&node, [0.0, 1.1], 9);
    watch
        .until(Duration::from_secs(20), |t| {
            t.phase().is_some_and(|p| p.name() == "swing")
        })
        .expect("a swing");
    stack.rallyd.kill();
    let old = watch.sent.last().map_or(0, |c| c.sequence);
    watch.sent.clear();
    stack.rallyd = domain.rallyd(&[]);
    watch.until(Duration::from_secs(5), |t| t.ticks > 200);
    let first = watch
        .sent
        .first()
        .copied()
        .expect("the new rallyd commands");
    assert!(
        first.sequence > old,
        "it continues the sequence: {} after {old}",
        first.sequence
    );
    // The backend took it: a later state names it (or a newer one) and nothing rejected.
    let mut taken = false;
    while let Ok(Some(s)) = states.receive() {
        if s.command_sequence >= first.sequence && s.rejected_commands == 0 {
            taken = true;
        }
    }
    assert!(taken, "the sim accepts the new rallyd's commands");
    let limits = rallyd::config::RallydConfig::default()
        .control
        .acceleration_limits;
    for pair in watch.sent.windows(2) {
        for (j, limit) in limits.iter().enumerate() {
            let change = (pair[1].qd[j] - pair[0].qd[j]) / 0.002;
            assert!(change.abs() <= limit + 1e-6, "joint {j}: {change} rad/s²");
        }
    }
}
