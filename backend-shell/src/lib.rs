//! rally-backend-shell: the arm side of rally's backend contract (docs/backend-contract.md),
//! written once, the ros2_control way — the framework owns the checks, the hardware
//! implements read and write.
//!
//! - [`Contract`]: every command checked in the contract's order (mode, finite, fresh,
//!   in range), sequences, rejection reasons and counts, the status flags, the command
//!   timeout, and the controlled stop — when told to hold or when commands stop, the
//!   arm brakes from its measured motion within the backend's acceleration and jerk
//!   limits and then holds where it stopped; pure, no I/O.
//! - [`Shell`]: the contract on iceoryx2 — commands in, joint states out — paced in real
//!   time on absolute deadlines (the same deadline code as rallyd's timer) or in
//!   lockstep (one period per command).
//! - [`Arm`]: what an arm implements: read its measured state, write a setpoint, and
//!   (a simulator) step its world a period. rally-sim's rapier3d world and the mirror
//!   example are arms; a hardware adapter is one more (docs/own-robot.md).

#![warn(missing_docs, unreachable_pub)]

mod contract;
mod shell;

pub use contract::{Contract, ContractConfig, Drive, Setpoint};
pub use shell::{Pacing, Shell, ShellError};

use rally_core::robot::DOF;

/// The arm as measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    /// Joint angles, rad.
    pub q: [f64; DOF],
    /// Joint speeds, rad/s.
    pub qd: [f64; DOF],
    /// Joint torques applied, N·m (0 where the arm cannot tell).
    pub torque: [f64; DOF],
    /// The arm is in a fault it does not recover from by itself (an E-stop, a motor
    /// fault): rallyd stops commanding it while it lasts.
    pub fault: bool,
}

/// What an arm implements; the shell does everything else of the contract.
pub trait Arm {
    /// The backend's clock now, ns: CLOCK_MONOTONIC since the backend started for
    /// hardware ([`rally_program::clock::monotonic_ns`] less the start), the world's
    /// time for a simulator. A state is stamped with it when it is read.
    fn clock_ns(&mut self) -> u64;

    /// The arm as measured now.
    fn read(&mut self) -> ArmState;

    /// Drives the arm towards `setpoint` until the next write (a joint controller
    /// follows q and q̇; q̈ and the torque are feed-forward for one that uses them).
    fn write(&mut self, setpoint: &Setpoint);

    /// One control period passes: a simulator steps its world; hardware does nothing
    /// (its time passes by itself).
    fn advance(&mut self) {}

    /// After each joint state is published: a simulator publishes what else it has
    /// (the ball, its clock, events).
    fn published(&mut self, _state: &rally_ipc::messages::JointState) {}

    /// While the shell waits for the next period (a deadline, or a command in
    /// lockstep): serve what the backend serves besides the contract (the sim's
    /// launches).
    fn serve(&mut self) {}
}
