//! A minimal arm backend: it takes rallyd's joint commands and publishes joint states at
//! 500 Hz, its "arm" following each accepted setpoint exactly (as ros2_control's mock
//! hardware mirrors commands into states). Everything a hardware adapter must do is here
//! in miniature: check each command, hold when they stop, say what it rejected.
//!
//! `cargo run --release --example mirror_backend` (in the domain of `RALLY_IOX2_PREFIX`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rally_core::robot::{DOF, REST};
use rally_ipc::messages::{CommandMode, CommandRejection, JointCommand, JointState, status};
use rally_ipc::{open_node, services};

/// The arm's joint ranges (config/wam7.urdf).
const LOWER: [f64; DOF] = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0];
const UPPER: [f64; DOF] = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0];
/// Commands older than this on the backend's clock are stale; this long without one,
/// the arm holds.
const COMMAND_TIMEOUT_NS: u64 = 50_000_000;

fn main() {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).expect("a signal handler");
    let node = open_node("mirror-backend").expect("a node");
    let commands = services::JOINT_COMMAND
        .subscriber(&node)
        .expect("a command subscriber");
    let states = services::JOINT_STATE
        .publisher(&node)
        .expect("the one state publisher");

    // The backend's clock: CLOCK_MONOTONIC since it started.
    let started = Instant::now();
    let now_ns = || started.elapsed().as_nanos() as u64;
    let (mut q, mut qd) = (REST, [0.0; DOF]);
    let (mut accepted, mut accepted_at, mut holding) = (0u64, 0u64, true);
    let (mut rejected, mut last_rejection) = (0u64, CommandRejection::None);
    let mut sequence = 0u64;
    let period = Duration::from_millis(2);
    let mut deadline = started + period;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
        deadline += period;
        let now = now_ns();
        // Every command waiting is checked; the newest good one wins.
        while let Ok(Some(command)) = commands.receive() {
            match check(&command, accepted, now) {
                Ok(CommandMode::Track) => {
                    (q, qd, holding) = (command.q, command.qd, false);
                    (accepted, accepted_at, last_rejection) =
                        (command.sequence, now, CommandRejection::None);
                }
                Ok(CommandMode::Hold) => {
                    (qd, holding) = ([0.0; DOF], true);
                    (accepted, accepted_at, last_rejection) =
                        (command.sequence, now, CommandRejection::None);
                }
                Err(why) => {
                    rejected += 1;
                    last_rejection = why;
                }
            }
        }
        let timed_out = accepted > 0 && now.saturating_sub(accepted_at) > COMMAND_TIMEOUT_NS;
        if timed_out {
            (qd, holding) = ([0.0; DOF], true);
        }
        let mut flags = if holding {
            status::HOLDING
        } else {
            status::TRACKING
        };
        if timed_out {
            flags |= status::COMMAND_TIMEOUT;
        }
        if last_rejection != CommandRejection::None {
            flags |= status::REJECTED;
        }
        sequence += 1;
        let state = JointState {
            sequence,
            // Stamped when "measured": now.
            timestamp_ns: now,
            q,
            qd,
            torque: [0.0; DOF],
            status: flags,
            last_rejection: last_rejection as u32,
            rejected_commands: rejected,
            command_sequence: accepted,
        };
        if states.send_copy(state).is_err() {
            eprintln!("mirror_backend: a state could not be sent");
        }
    }
}

/// The checks of docs/backend-contract.md, in its order: mode, finite, fresh, in range.
fn check(command: &JointCommand, accepted: u64, now: u64) -> Result<CommandMode, CommandRejection> {
    let mode = command.mode().ok_or(CommandRejection::UnknownMode)?;
    let values = command
        .q
        .iter()
        .chain(&command.qd)
        .chain(&command.qdd)
        .chain(&command.torque);
    if values.clone().any(|v| !v.is_finite()) {
        return Err(CommandRejection::NonFinite);
    }
    if command.sequence <= accepted || command.timestamp_ns + COMMAND_TIMEOUT_NS < now {
        return Err(CommandRejection::Stale);
    }
    if mode == CommandMode::Track
        && (0..DOF).any(|j| !(LOWER[j]..=UPPER[j]).contains(&command.q[j]))
    {
        return Err(CommandRejection::OutOfRange);
    }
    Ok(mode)
}
