//! A backend for benchmarks that need rallyd without the sim: it publishes joint states
//! every period on absolute deadlines, stamped at publication on CLOCK_MONOTONIC, each the
//! last command's setpoint (a perfectly tracking arm, as ros2_control's mock hardware
//! mirrors commands into states).

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use rally_ipc::messages::{DOF, JointCommand, JointState};
use rally_ipc::{open_node_with_prefix, services};
use rally_program::clock::{monotonic_ns, setup_realtime, sleep_until};

/// The mirrored arm: the last command's setpoint is the next state.
pub struct Mirror {
    q: [f64; DOF],
    qd: [f64; DOF],
    command_sequence: u64,
}

impl Mirror {
    pub fn at(q: [f64; DOF]) -> Self {
        Self {
            q,
            qd: [0.0; DOF],
            command_sequence: 0,
        }
    }

    pub fn follow(&mut self, command: &JointCommand) {
        self.q = command.q;
        self.qd = command.qd;
        self.command_sequence = command.sequence;
    }
}

/// Publishes `mirror`'s state every `period_ns` until `stop`, in the domain `prefix`.
pub fn publish_states(prefix: &str, period_ns: u64, stop: &AtomicBool, mirror: &Mutex<Mirror>) {
    // 1 ns timer slack only: a late wake delays a state but not its stamp.
    let _ = setup_realtime(0, false, None);
    let node = open_node_with_prefix("bench_backend", Some(prefix)).expect("a node");
    let states = services::JOINT_STATE
        .publisher(&node)
        .expect("a state publisher");
    let mut deadline = monotonic_ns() + period_ns;
    let mut sequence = 0;
    while !stop.load(Ordering::SeqCst) {
        if sleep_until(deadline, 50_000, stop).is_none() {
            return;
        }
        deadline += period_ns;
        let Ok(m) = mirror.lock() else { return };
        sequence += 1;
        let state = JointState::tracking(sequence, monotonic_ns(), m.q, m.qd, m.command_sequence);
        drop(m);
        let _ = states.send_copy(state);
    }
}
