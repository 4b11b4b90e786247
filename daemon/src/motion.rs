//! What a backend sees of rallyd's command stream, measured: whether every tracking
//! command keeps inside the ranges less the margin (never moving further out at the
//! margin), whether each q̇ is q's own central difference and each q̈ q̇'s, and how fast
//! q̇ changes, from the arm's measured q̇ at the first command on. `rallyd --replay`
//! prints it for a recording; tests hold rallyd to it.

use rally_core::robot::DOF;
use rally_ipc::messages::{CommandMode, JointCommand, JointState};
use serde::Serialize;

use crate::safety::Limits;

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Motion {
    /// Tracking commands checked.
    pub commands: u64,
    /// Commands with a q outside the range less the margin.
    pub outside: u64,
    /// Commands at the margin whose q̇ points further out.
    pub out_at_margin: u64,
    /// The largest |q̇ − (q_{k+1} − q_{k−1})/2Δt|, rad/s, and the same of q̈ against q̇.
    pub velocity_mismatch: f64,
    pub acceleration_mismatch: f64,
    /// The largest |Δq̇/Δt| over the limit's share (1: at the limit), the first command
    /// against the measured q̇.
    pub acceleration_share: f64,
}

/// Checks `commands` (with the state each was computed from) against `limits`, ticks
/// `period` apart. Runs of tracking commands are checked within; a hold breaks a run.
pub fn check(
    commands: &[(JointCommand, Option<JointState>)],
    limits: &Limits,
    period: f64,
) -> Motion {
    let mut m = Motion::default();
    let track = |c: &JointCommand| c.mode() == Some(CommandMode::Track);
    for (k, (c, state)) in commands.iter().enumerate() {
        if !track(c) {
            continue;
        }
        m.commands += 1;
        for j in 0..DOF {
            let (q, v) = (c.q[j], c.qd[j]);
            if q < limits.lower[j] - 1e-9 || q > limits.upper[j] + 1e-9 {
                m.outside += 1;
            }
            if (q >= limits.upper[j] - 1e-9 && v > 1e-9)
                || (q <= limits.lower[j] + 1e-9 && v < -1e-9)
            {
                m.out_at_margin += 1;
            }
        }
        // The change of q̇ from the last tracking command, or from the arm as measured.
        let before = match k.checked_sub(1).map(|i| &commands[i]) {
            Some((previous, _)) if track(previous) => Some(previous.qd),
            _ => state.map(|s| s.qd),
        };
        if let Some(before) = before {
            for ((qd, before), limit) in c.qd.iter().zip(before).zip(&limits.acceleration) {
                let share = ((qd - before) / period).abs() / limit;
                m.acceleration_share = m.acceleration_share.max(share);
            }
        }
        if k == 0 || k + 1 >= commands.len() {
            continue;
        }
        let (previous, next) = (&commands[k - 1].0, &commands[k + 1].0);
        if !(track(previous) && track(next)) {
            continue;
        }
        for j in 0..DOF {
            let central_q = (next.q[j] - previous.q[j]) / (2.0 * period);
            let central_qd = (next.qd[j] - previous.qd[j]) / (2.0 * period);
            m.velocity_mismatch = m.velocity_mismatch.max((c.qd[j] - central_q).abs());
            m.acceleration_mismatch = m.acceleration_mismatch.max((c.qdd[j] - central_qd).abs());
        }
    }
    m
}

impl std::fmt::Display for Motion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} tracking commands: {} outside the range less the margin, {} moving out at it; \
             q̇ within {:.4} rad/s of q's central difference, q̈ within {:.2} rad/s² of q̇'s; \
             |Δq̇/Δt| up to {:.0} % of the acceleration limit",
            self.commands,
            self.outside,
            self.out_at_margin,
            self.velocity_mismatch,
            self.acceleration_mismatch,
            100.0 * self.acceleration_share
        )
    }
}
