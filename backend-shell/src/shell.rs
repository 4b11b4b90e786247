//! The contract on iceoryx2: joint commands in, joint states out, one period at a time.
//! Each period the commands that arrived are checked by the [`Contract`], the arm is
//! written its setpoint, (a simulator) steps, is read, and its state is published:
//!
//! - in real time, on absolute deadlines a period apart ([`Deadlines`], rallyd's own
//!   timer's), every command waiting checked and the newest good one applied; a late
//!   wake skips the periods it missed rather than running them back to back;
//! - in lockstep, one period per command received, accepted or not — the sim's clock is
//!   the time every process follows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rally_ipc::iceoryx2::port::update_connections::UpdateConnections;
use rally_ipc::messages::{JointCommand, JointState};
use rally_ipc::{IpcError, Node, Publisher, Subscriber, services};
use rally_program::clock::Deadlines;

use crate::{Arm, ArmState, Contract, ContractConfig};

/// How the shell is paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// A period every `period` on the wall clock.
    RealTime,
    /// A period per command received.
    Lockstep,
}

/// Why the shell stopped serving.
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    /// Opening or using an iceoryx2 port failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A joint state could not be published.
    #[error("publishing a joint state: {0}")]
    Publish(String),
}

/// How long lockstep waits between looks for a command.
const LOCKSTEP_POLL: Duration = Duration::from_micros(20);
/// How often a waiting lockstep shell sets up connections for late subscribers, so
/// they receive the last state (the history) rather than wait for the next command.
const LOCKSTEP_CONNECT: Duration = Duration::from_millis(5);

/// The backend process around an [`Arm`]: its ports, the [`Contract`], and the
/// pacing — real time on absolute deadlines, or lockstep with rallyd's commands.
pub struct Shell {
    contract: Contract,
    commands: Subscriber<JointCommand>,
    states: Publisher<JointState>,
    measured: ArmState,
    period: f64,
}

impl Shell {
    /// The contract's ports in `node`'s domain for `arm`, holding it where it stands.
    pub fn open(
        node: &Node,
        config: ContractConfig,
        arm: &mut dyn Arm,
    ) -> Result<Self, ShellError> {
        let commands = services::JOINT_COMMAND.subscriber(node)?;
        let states = services::JOINT_STATE.publisher(node)?;
        let measured = arm.read();
        let period = config.period;
        Ok(Self {
            contract: Contract::new(config, &measured.q),
            commands,
            states,
            measured,
            period,
        })
    }

    /// Publishes the arm's state as it stands (before the first period).
    pub fn publish(&mut self, arm: &mut dyn Arm) -> Result<JointState, ShellError> {
        let stamp = arm.clock_ns();
        let state = self.contract.state(&self.measured, stamp);
        self.states
            .send_copy(state)
            .map_err(|e| ShellError::Publish(e.to_string()))?;
        arm.published(&state);
        Ok(state)
    }

    /// One period with the commands `arrived`: checked, the setpoint written, the world
    /// stepped, the arm read and its state published.
    pub fn period(
        &mut self,
        arm: &mut dyn Arm,
        arrived: &[JointCommand],
    ) -> Result<JointState, ShellError> {
        let now = arm.clock_ns();
        for command in arrived {
            let _ = self.contract.receive(command, now);
        }
        self.drive(arm, now)
    }

    /// The rest of a period whose commands the contract has taken.
    fn drive(&mut self, arm: &mut dyn Arm, now: u64) -> Result<JointState, ShellError> {
        let setpoint = self.contract.setpoint(now, &self.measured);
        arm.write(&setpoint);
        arm.advance();
        self.measured = arm.read();
        self.publish(arm)
    }

    /// Runs `arm` until `stop` is set.
    pub fn run(
        &mut self,
        arm: &mut dyn Arm,
        pacing: Pacing,
        stop: &AtomicBool,
    ) -> Result<(), ShellError> {
        self.publish(arm)?;
        match pacing {
            Pacing::RealTime => self.real_time(arm, stop),
            Pacing::Lockstep => self.lockstep(arm, stop),
        }
    }

    fn real_time(&mut self, arm: &mut dyn Arm, stop: &AtomicBool) -> Result<(), ShellError> {
        let period_ns = (self.period * 1e9).round() as u64;
        let mut deadlines = Deadlines::new(period_ns, 0);
        while !stop.load(Ordering::SeqCst) {
            arm.serve();
            if deadlines.wait(stop).is_none() {
                break;
            }
            // Every command waiting, oldest first: the newest good one wins.
            let now = arm.clock_ns();
            while let Some(command) = self.commands.receive().ok().flatten() {
                let _ = self.contract.receive(&command, now);
            }
            self.drive(arm, now)?;
            let _ = self.states.update_connections();
        }
        Ok(())
    }

    fn lockstep(&mut self, arm: &mut dyn Arm, stop: &AtomicBool) -> Result<(), ShellError> {
        let mut last_connect = Instant::now();
        while !stop.load(Ordering::SeqCst) {
            arm.serve();
            let received = self
                .commands
                .receive()
                .map_err(|e| IpcError::new("receiving a command", e))?;
            let Some(command) = received.map(|sample| *sample) else {
                if last_connect.elapsed() > LOCKSTEP_CONNECT {
                    let _ = self.states.update_connections();
                    last_connect = Instant::now();
                }
                std::thread::sleep(LOCKSTEP_POLL);
                continue;
            };
            self.period(arm, &[command])?;
        }
        Ok(())
    }

    /// The contract's state (counts, drive), for status and tests.
    pub fn contract(&self) -> &Contract {
        &self.contract
    }
}
