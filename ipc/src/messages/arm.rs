//! The backend contract: joint commands in, joint states out (docs/backend-contract.md).

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use super::DOF;

/// What a joint command asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandMode {
    /// Track the setpoints (q, q̇, q̈, plus the feed-forward torque if flagged).
    Track = 1,
    /// Hold the current position; the setpoints are ignored.
    Hold = 2,
}

/// rallyd → backend, 500 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::JointCommand")]
#[repr(C)]
pub struct JointCommand {
    /// Strictly increasing; a command that does not increase it is rejected.
    pub sequence: u64,
    /// When rallyd computed it, on the backend's clock (the stamp of the state it used).
    pub timestamp_ns: u64,
    /// A [`CommandMode`] as u32; anything else is rejected.
    pub mode: u32,
    /// 1 when `torque` is to be added as feed-forward.
    pub has_torque: u32,
    /// Joint angles to track, rad.
    pub q: [f64; DOF],
    /// Joint speeds to track, rad/s.
    pub qd: [f64; DOF],
    /// Joint accelerations to track, rad/s².
    pub qdd: [f64; DOF],
    /// Feed-forward torque, N·m (used when `has_torque` is 1).
    pub torque: [f64; DOF],
    /// For tracing latency (backends ignore both): the sequence of the newest tracker
    /// observation rallyd had taken in when it computed this command (0: none yet), and
    /// when it published it on CLOCK_MONOTONIC, ns.
    pub observation_sequence: u64,
    /// When rallyd published it, CLOCK_MONOTONIC, ns (0: not stamped).
    pub published_ns: u64,
}

impl JointCommand {
    /// Track the setpoints `q`, `qd`, `qdd`, stamped `timestamp_ns` on the backend's clock.
    pub fn track(
        sequence: u64,
        timestamp_ns: u64,
        q: [f64; DOF],
        qd: [f64; DOF],
        qdd: [f64; DOF],
    ) -> Self {
        Self {
            sequence,
            timestamp_ns,
            mode: CommandMode::Track as u32,
            has_torque: 0,
            q,
            qd,
            qdd,
            torque: [0.0; DOF],
            observation_sequence: 0,
            published_ns: 0,
        }
    }

    /// Hold where the arm is: `q` is the measured posture (backends ignore the setpoints).
    pub fn hold(sequence: u64, timestamp_ns: u64, q: [f64; DOF]) -> Self {
        Self {
            mode: CommandMode::Hold as u32,
            ..Self::track(sequence, timestamp_ns, q, [0.0; DOF], [0.0; DOF])
        }
    }

    /// The command's mode, if it is one ([`CommandMode`]).
    pub fn mode(&self) -> Option<CommandMode> {
        match self.mode {
            1 => Some(CommandMode::Track),
            2 => Some(CommandMode::Hold),
            _ => None,
        }
    }
}

/// Why the backend rejected the last rejected command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandRejection {
    /// No command rejected yet.
    None = 0,
    /// A setpoint was NaN or infinite.
    NonFinite = 1,
    /// The mode is neither Track nor Hold.
    UnknownMode = 2,
    /// Older than the command timeout, or not newer than the last accepted one.
    Stale = 3,
    /// A Track command's q lies outside a joint's range.
    OutOfRange = 4,
}

impl CommandRejection {
    /// Every reason, in the order of their values.
    pub const ALL: [Self; 5] = [
        Self::None,
        Self::NonFinite,
        Self::UnknownMode,
        Self::Stale,
        Self::OutOfRange,
    ];

    /// The reason of wire value `value`, if it is one.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|r| *r as u32 == value)
    }

    /// The reason's name as `rally status` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::NonFinite => "non_finite",
            Self::UnknownMode => "unknown_mode",
            Self::Stale => "stale",
            Self::OutOfRange => "out_of_range",
        }
    }
}

/// Status bits of a joint state.
pub mod status {
    /// Tracking the last command.
    pub const TRACKING: u32 = 1;
    /// Holding position: no command yet, a Hold command, or commands timed out.
    pub const HOLDING: u32 = 1 << 1;
    /// Commands stopped for longer than the timeout (cleared when they return).
    pub const COMMAND_TIMEOUT: u32 = 1 << 2;
    /// The last command was rejected (see `last_rejection`).
    pub const REJECTED: u32 = 1 << 3;
    /// The backend is in a fault it does not recover from by itself.
    pub const FAULT: u32 = 1 << 4;
}

/// backend → rallyd, 500 Hz: the arm as measured.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::JointState")]
#[repr(C)]
pub struct JointState {
    /// Strictly increasing, one per state.
    pub sequence: u64,
    /// When q and q̇ were measured, on the backend's clock.
    pub timestamp_ns: u64,
    /// Joint angles, rad (NaN is dropped by rallyd and counted).
    #[serde(with = "super::nan::array")]
    pub q: [f64; DOF],
    /// Joint speeds, rad/s.
    #[serde(with = "super::nan::array")]
    pub qd: [f64; DOF],
    /// The torque the joint controller applied, N·m.
    #[serde(with = "super::nan::array")]
    pub torque: [f64; DOF],
    /// `status` bits.
    pub status: u32,
    /// A [`CommandRejection`] as u32: the reason of the last rejection (None once a
    /// command is accepted again).
    pub last_rejection: u32,
    /// Commands rejected since the backend started.
    pub rejected_commands: u64,
    /// The sequence of the last command accepted (0 before the first).
    pub command_sequence: u64,
}

impl JointState {
    /// Nothing measured: sequence 0, every joint at zero, no status flag, nothing
    /// commanded or rejected.
    pub const ZERO: Self = Self {
        sequence: 0,
        timestamp_ns: 0,
        q: [0.0; DOF],
        qd: [0.0; DOF],
        torque: [0.0; DOF],
        status: 0,
        last_rejection: 0,
        rejected_commands: 0,
        command_sequence: 0,
    };

    /// An arm tracking its command at (q, q̇), no torque reported, nothing rejected: what
    /// a mirroring backend (benchmarks, tests, examples) publishes.
    pub fn tracking(
        sequence: u64,
        timestamp_ns: u64,
        q: [f64; DOF],
        qd: [f64; DOF],
        command_sequence: u64,
    ) -> Self {
        Self {
            sequence,
            timestamp_ns,
            q,
            qd,
            torque: [0.0; DOF],
            status: status::TRACKING,
            last_rejection: 0,
            rejected_commands: 0,
            command_sequence,
        }
    }

    /// The last rejection's reason, if `last_rejection` is one ([`CommandRejection`]).
    pub fn last_rejection(&self) -> Option<CommandRejection> {
        CommandRejection::from_u32(self.last_rejection)
    }
}

#[cfg(test)]
mod layout {
    //! The layouts docs/backend-contract.md gives another language, held to the code.
    use core::mem::{align_of, offset_of, size_of};

    use super::*;
    use crate::messages::BallObservation;

    #[test]
    fn the_documented_layouts_are_the_code_s() {
        assert_eq!(
            (size_of::<JointCommand>(), align_of::<JointCommand>()),
            (264, 8)
        );
        let command = [
            offset_of!(JointCommand, sequence),
            offset_of!(JointCommand, timestamp_ns),
            offset_of!(JointCommand, mode),
            offset_of!(JointCommand, has_torque),
            offset_of!(JointCommand, q),
            offset_of!(JointCommand, qd),
            offset_of!(JointCommand, qdd),
            offset_of!(JointCommand, torque),
            offset_of!(JointCommand, observation_sequence),
            offset_of!(JointCommand, published_ns),
        ];
        assert_eq!(command, [0, 8, 16, 20, 24, 80, 136, 192, 248, 256]);
        assert_eq!(
            (size_of::<JointState>(), align_of::<JointState>()),
            (208, 8)
        );
        let state = [
            offset_of!(JointState, sequence),
            offset_of!(JointState, timestamp_ns),
            offset_of!(JointState, q),
            offset_of!(JointState, qd),
            offset_of!(JointState, torque),
            offset_of!(JointState, status),
            offset_of!(JointState, last_rejection),
            offset_of!(JointState, rejected_commands),
            offset_of!(JointState, command_sequence),
        ];
        assert_eq!(state, [0, 8, 16, 72, 128, 184, 188, 192, 200]);
        assert_eq!(
            (size_of::<BallObservation>(), align_of::<BallObservation>()),
            (40, 8)
        );
        assert_eq!(
            [
                offset_of!(BallObservation, sequence),
                offset_of!(BallObservation, timestamp_ns),
                offset_of!(BallObservation, position)
            ],
            [0, 8, 16]
        );
    }
}
