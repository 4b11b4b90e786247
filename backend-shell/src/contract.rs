//! The contract's arm side as a state machine with no I/O: commands in, the setpoint of
//! each period and the joint state out.
//!
//! - A command is checked in the contract's order — UnknownMode, NonFinite, Stale (not
//!   after the last accepted sequence, or stamped older than the command timeout),
//!   OutOfRange (a Track command's q outside the joint ranges) — and the first check
//!   that fails is its reason. A rejected command changes nothing but the count, the
//!   reason and the REJECTED flag; an accepted one clears both.
//! - An accepted Track command is the setpoint until the next.
//! - An accepted Hold, or no accepted command for the command timeout, starts a
//!   controlled stop: from the arm's measured motion (q, q̇, and the acceleration of the
//!   setpoint it was following) each joint brakes as hard as the backend's limits and
//!   the arm's torques allow, along the arm's path ([`StopPlanner`],
//!   [`JointMotion::braked`]), then the arm holds where it stopped. Never a freeze at
//!   speed.

use rally_core::robot::{BrakeLimits, DOF, JointMotion, StopPlanner};
use rally_ipc::messages::{CommandMode, CommandRejection, JointCommand, JointState, status};

use crate::ArmState;

/// What the arm side needs to know of its arm.
#[derive(Clone, Debug)]
pub struct ContractConfig {
    /// The lower ends of the joint ranges a Track command's q must lie in, rad.
    pub lower: [f64; DOF],
    /// And their upper ends, rad.
    pub upper: [f64; DOF],
    /// Commands older than this on the backend's clock are stale; this long without an
    /// accepted one, the arm stops, ns.
    pub command_timeout_ns: u64,
    /// How hard the backend brakes each joint in a stop: the joints' limits, and the
    /// arm's dynamics when it knows them.
    pub stop: StopPlanner,
    /// The control period, s.
    pub period: f64,
}

/// What the arm is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drive {
    /// Following the last accepted Track command.
    Track,
    /// Braking to rest (told to hold, or commands stopped).
    Brake,
    /// At rest where it stopped (or where it was at the start).
    Hold,
}

/// A setpoint for the arm's joint controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    /// Joint angles, rad.
    pub q: [f64; DOF],
    /// Joint speeds, rad/s.
    pub qd: [f64; DOF],
    /// Joint accelerations, rad/s².
    pub qdd: [f64; DOF],
    /// Feed-forward torque, when the command carried one, N·m.
    pub torque: Option<[f64; DOF]>,
    /// What the arm is doing while it follows this setpoint.
    pub drive: Drive,
}

/// The arm side of the backend contract as state: the last accepted command, the
/// rejections by reason, the drive (track, brake, hold) and the stop under way. The
/// shell feeds it commands and states; a backend that runs its own loop may use it
/// alone.
pub struct Contract {
    config: ContractConfig,
    last_accepted: u64,
    /// When the last command was accepted, backend clock (None: never).
    accepted_at_ns: Option<u64>,
    rejected: u64,
    last_rejection: CommandRejection,
    drive: Drive,
    /// The last accepted Track command (while tracking).
    command: Option<JointCommand>,
    /// Each joint's setpoint motion while braking or holding, and its brake limits.
    motion: [JointMotion; DOF],
    brake: [BrakeLimits; DOF],
    /// A stop was asked for and starts from the next measured state.
    stop_pending: bool,
    state_sequence: u64,
}

impl Contract {
    /// Holding the arm at `q`, where it stands at the start; no command yet.
    pub fn new(config: ContractConfig, q: &[f64; DOF]) -> Self {
        Self {
            config,
            last_accepted: 0,
            accepted_at_ns: None,
            rejected: 0,
            last_rejection: CommandRejection::None,
            drive: Drive::Hold,
            command: None,
            motion: std::array::from_fn(|j| JointMotion::rest(q[j])),
            brake: [BrakeLimits {
                acceleration: 0.0,
                jerk: 0.0,
            }; DOF],
            stop_pending: false,
            state_sequence: 0,
        }
    }

    /// Takes `command` at `now_ns` (backend clock), or rejects it (counted and named).
    pub fn receive(
        &mut self,
        command: &JointCommand,
        now_ns: u64,
    ) -> Result<CommandMode, CommandRejection> {
        match self.check(command, now_ns) {
            Ok(mode) => {
                self.last_accepted = command.sequence;
                self.accepted_at_ns = Some(now_ns);
                self.last_rejection = CommandRejection::None;
                match mode {
                    CommandMode::Track => {
                        self.drive = Drive::Track;
                        self.command = Some(*command);
                        self.stop_pending = false;
                    }
                    CommandMode::Hold => self.stop(),
                }
                Ok(mode)
            }
            Err(why) => {
                self.rejected += 1;
                self.last_rejection = why;
                Err(why)
            }
        }
    }

    /// The contract's checks in its order.
    fn check(&self, command: &JointCommand, now_ns: u64) -> Result<CommandMode, CommandRejection> {
        let mode = command.mode().ok_or(CommandRejection::UnknownMode)?;
        let values = command.q.iter().chain(&command.qd).chain(&command.qdd);
        if values.chain(&command.torque).any(|v| !v.is_finite()) {
            return Err(CommandRejection::NonFinite);
        }
        let stale = command
            .timestamp_ns
            .saturating_add(self.config.command_timeout_ns)
            < now_ns;
        if command.sequence <= self.last_accepted || stale {
            return Err(CommandRejection::Stale);
        }
        let (lower, upper) = (&self.config.lower, &self.config.upper);
        if mode == CommandMode::Track
            && (0..DOF).any(|j| !(lower[j]..=upper[j]).contains(&command.q[j]))
        {
            return Err(CommandRejection::OutOfRange);
        }
        Ok(mode)
    }

    /// A stop from the next measured state on (a Hold, or commands timed out).
    fn stop(&mut self) {
        if self.drive == Drive::Track {
            self.stop_pending = true;
            self.drive = Drive::Brake;
        }
    }

    /// Whether the last accepted command is older than the timeout at `now_ns`.
    pub fn timed_out(&self, now_ns: u64) -> bool {
        self.accepted_at_ns
            .is_some_and(|at| now_ns.saturating_sub(at) > self.config.command_timeout_ns)
    }

    /// The setpoint for the period starting at `now_ns`, the arm last measured at
    /// `measured`.
    pub fn setpoint(&mut self, now_ns: u64, measured: &ArmState) -> Setpoint {
        if self.drive == Drive::Track && self.timed_out(now_ns) {
            self.stop();
        }
        if self.stop_pending {
            // From the arm's own motion, with the acceleration it was being driven at.
            let driven = self.command.map_or([0.0; DOF], |c| c.qdd);
            self.motion = std::array::from_fn(|j| JointMotion {
                q: measured.q[j],
                v: measured.qd[j],
                a: driven[j],
            });
            self.brake = self.config.stop.limits(&measured.q, &measured.qd, &driven);
            self.stop_pending = false;
        }
        match (self.drive, self.command) {
            (Drive::Track, Some(command)) => Setpoint {
                q: command.q,
                qd: command.qd,
                qdd: command.qdd,
                torque: (command.has_torque == 1).then_some(command.torque),
                drive: Drive::Track,
            },
            _ => self.braked(),
        }
    }

    /// The next setpoint of the stop (or of the hold once it has stopped).
    fn braked(&mut self) -> Setpoint {
        let period = self.config.period;
        for (motion, limits) in self.motion.iter_mut().zip(&self.brake) {
            *motion = motion.braked(limits, period);
        }
        if self.motion.iter().all(JointMotion::at_rest) {
            self.drive = Drive::Hold;
        }
        Setpoint {
            q: std::array::from_fn(|j| self.motion[j].q),
            qd: std::array::from_fn(|j| self.motion[j].v),
            qdd: std::array::from_fn(|j| self.motion[j].a),
            torque: None,
            drive: self.drive,
        }
    }

    /// The joint state of `measured`, stamped `stamp_ns` (when it was measured).
    pub fn state(&mut self, measured: &ArmState, stamp_ns: u64) -> JointState {
        self.state_sequence += 1;
        let mut flags = match self.drive {
            Drive::Track => status::TRACKING,
            Drive::Brake | Drive::Hold => status::HOLDING,
        };
        if self.timed_out(stamp_ns) {
            flags |= status::COMMAND_TIMEOUT;
        }
        if self.last_rejection != CommandRejection::None {
            flags |= status::REJECTED;
        }
        if measured.fault {
            flags |= status::FAULT;
        }
        JointState {
            sequence: self.state_sequence,
            timestamp_ns: stamp_ns,
            q: measured.q,
            qd: measured.qd,
            torque: measured.torque,
            status: flags,
            last_rejection: self.last_rejection as u32,
            rejected_commands: self.rejected,
            command_sequence: self.last_accepted,
        }
    }

    /// What the arm is doing now.
    pub fn drive(&self) -> Drive {
        self.drive
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rally_core::robot::REST;

    const MS: u64 = 1_000_000;
    const DT: f64 = 0.002;

    fn config() -> ContractConfig {
        ContractConfig {
            lower: [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0],
            upper: [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0],
            command_timeout_ns: 50 * MS,
            stop: StopPlanner::new(
                None,
                0.8,
                [BrakeLimits {
                    acceleration: 100.0,
                    jerk: 8000.0,
                }; DOF],
            ),
            period: DT,
        }
    }

    fn measured(q: [f64; DOF], qd: [f64; DOF]) -> ArmState {
        ArmState {
            q,
            qd,
            torque: [0.0; DOF],
            fault: false,
        }
    }

    /// The contract's order: the first failing check names the rejection; nothing but
    /// the count and the reason changes, and an accepted command clears the reason.
    #[test]
    fn commands_are_checked_in_the_contracts_order() {
        let mut contract = Contract::new(config(), &REST);
        let now = 100 * MS;
        let good = JointCommand::track(1, now, REST, [0.0; DOF], [0.0; DOF]);
        let mut nan_and_unknown = good;
        nan_and_unknown.mode = 7;
        nan_and_unknown.q[0] = f64::NAN;
        assert_eq!(
            contract.receive(&nan_and_unknown, now),
            Err(CommandRejection::UnknownMode)
        );
        let mut nan_and_stale = good;
        nan_and_stale.qd[2] = f64::INFINITY;
        nan_and_stale.timestamp_ns = 0;
        assert_eq!(
            contract.receive(&nan_and_stale, now),
            Err(CommandRejection::NonFinite)
        );
        let mut stale_and_out = good;
        stale_and_out.timestamp_ns = now - 51 * MS;
        stale_and_out.q[0] = 9.0;
        assert_eq!(
            contract.receive(&stale_and_out, now),
            Err(CommandRejection::Stale)
        );
        let mut out = good;
        out.q[3] = 3.2;
        assert_eq!(
            contract.receive(&out, now),
            Err(CommandRejection::OutOfRange)
        );
        // A Hold is not checked for its q.
        let mut hold = JointCommand::hold(1, now, REST);
        hold.q[3] = 3.2;
        assert_eq!(contract.receive(&hold, now), Ok(CommandMode::Hold));
        let state = contract.state(&measured(REST, [0.0; DOF]), now);
        assert_eq!(state.rejected_commands, 4);
        assert_eq!(state.last_rejection, CommandRejection::None as u32);
        assert_eq!(state.command_sequence, 1);
        assert_eq!(contract.receive(&good, now), Err(CommandRejection::Stale));
    }

    /// Told to hold at 2.5 rad/s, the arm brakes from its measured motion within the
    /// limits and holds where it stopped: v²/(2A) + v·A/(2J) on from where it was.
    #[test]
    fn a_hold_at_full_speed_brakes_within_the_limits_and_holds_where_it_stopped() {
        let mut contract = Contract::new(config(), &REST);
        let speed = [2.5, -1.0, 0.0, 0.5, 0.0, 0.0, 0.0];
        let track = JointCommand::track(1, 0, REST, speed, [0.0; DOF]);
        contract.receive(&track, 0).unwrap();
        assert_eq!(
            contract.setpoint(0, &measured(REST, speed)).drive,
            Drive::Track
        );
        contract
            .receive(&JointCommand::hold(2, 0, REST), 0)
            .unwrap();
        let mut setpoints = Vec::new();
        let mut arm = measured(REST, speed);
        for k in 0..100 {
            let setpoint = contract.setpoint(k * 2 * MS, &arm);
            (arm.q, arm.qd) = (setpoint.q, setpoint.qd);
            setpoints.push(setpoint);
        }
        assert_eq!(setpoints.last().map(|s| s.drive), Some(Drive::Hold));
        let mut before = (speed, [0.0; DOF]);
        for s in &setpoints {
            for j in 0..DOF {
                assert!(s.qdd[j].abs() <= 100.0 + 1e-9);
                assert!((s.qd[j] - before.0[j]).abs() <= 100.0 * DT + 1e-9);
                assert!((s.qdd[j] - before.1[j]).abs() <= 8000.0 * DT + 1e-9);
            }
            before = (s.qd, s.qdd);
        }
        let stopped = setpoints.last().map_or(REST, |s| s.q);
        let travel = stopped[0] - REST[0];
        let expected = 2.5 * 2.5 / 200.0 + 2.5 * 100.0 / 16000.0;
        assert!(
            (travel - expected).abs() < 0.01,
            "{travel} against {expected}"
        );
        assert_eq!(setpoints.last().map(|s| s.qd), Some([0.0; DOF]));
    }

    /// Commands that stop: within the timeout the arm keeps its last command; past it,
    /// the state says COMMAND_TIMEOUT and HOLDING and the arm brakes; the next good
    /// command is tracked again.
    #[test]
    fn commands_that_stop_time_out_into_a_stop_and_resume_with_the_next() {
        let mut contract = Contract::new(config(), &REST);
        let arm = measured(REST, [0.0; DOF]);
        let track = JointCommand::track(1, 0, REST, [0.0; DOF], [0.0; DOF]);
        contract.receive(&track, 0).unwrap();
        assert_eq!(contract.setpoint(40 * MS, &arm).drive, Drive::Track);
        let state = contract.state(&arm, 40 * MS);
        assert_eq!(state.status, status::TRACKING);
        assert_ne!(contract.setpoint(52 * MS, &arm).drive, Drive::Track);
        let state = contract.state(&arm, 52 * MS);
        assert_eq!(state.status, status::HOLDING | status::COMMAND_TIMEOUT);
        let again = JointCommand::track(2, 60 * MS, REST, [0.0; DOF], [0.0; DOF]);
        contract.receive(&again, 60 * MS).unwrap();
        assert_eq!(contract.setpoint(60 * MS, &arm).drive, Drive::Track);
    }
}
