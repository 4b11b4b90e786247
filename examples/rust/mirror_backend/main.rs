//! A minimal arm backend: its "arm" follows each setpoint exactly (as ros2_control's
//! mock hardware mirrors commands into states), behind the backend shell, which does
//! everything else of the contract — checks each command in order, counts and names
//! rejections, brakes the arm to rest when told to hold or when commands stop, paces
//! the periods on absolute deadlines. A hardware adapter is this file with `read` and
//! `write` talking to the arm (docs/own-robot.md).
//!
//! `cargo run --release --example mirror_backend` (in the domain of `RALLY_IOX2_PREFIX`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rally_backend_shell::{Arm, ArmState, ContractConfig, Pacing, Setpoint, Shell};
use rally_core::robot::{BrakeLimits, DOF, REST, StopPlanner};
use rally_ipc::open_node;
use rally_program::clock::monotonic_ns;

/// An arm that is wherever it was last told to be.
struct Mirror {
    q: [f64; DOF],
    qd: [f64; DOF],
    /// CLOCK_MONOTONIC when the backend started: its clock counts from here.
    started_ns: u64,
}

impl Arm for Mirror {
    fn clock_ns(&mut self) -> u64 {
        monotonic_ns() - self.started_ns
    }

    fn read(&mut self) -> ArmState {
        ArmState {
            q: self.q,
            qd: self.qd,
            torque: [0.0; DOF],
            fault: false,
        }
    }

    fn write(&mut self, setpoint: &Setpoint) {
        (self.q, self.qd) = (setpoint.q, setpoint.qd);
    }
}

fn main() {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).expect("a signal handler");
    let node = open_node("mirror-backend").expect("a node");
    let mut arm = Mirror {
        q: REST,
        qd: [0.0; DOF],
        started_ns: monotonic_ns(),
    };
    // The arm's joint ranges (config/wam7.urdf), its timeout and how hard it brakes (a
    // mirror has no inertia to mind: the limits alone; an adapter passes its model).
    let brake = [BrakeLimits {
        acceleration: 100.0,
        jerk: 8000.0,
    }; DOF];
    let contract = ContractConfig {
        lower: [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0],
        upper: [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0],
        command_timeout_ns: 50_000_000,
        stop: StopPlanner::new(None, 1.0, brake),
        period: 0.002,
    };
    let mut shell = Shell::open(&node, contract, &mut arm).expect("the contract's ports");
    if let Err(e) = shell.run(&mut arm, Pacing::RealTime, &stop) {
        eprintln!("mirror_backend: {e}");
        std::process::exit(1);
    }
}
