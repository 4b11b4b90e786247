//! Aiming the stroke under way anew as the ball's prediction firms (see
//! [`crate::config::Reaim`]): the commit is T ahead, when a spinning ball's crossing can
//! still be centimetres off, and the tracker keeps seeing the ball until the hit.

use nalgebra::Vector3;
use rally_core::ball::Crossing;
use rally_core::estimation::BallEstimator;
use rally_core::movement::Handover;
use rally_core::robot::DOF;
use rally_ipc::to_ns;

use super::Controller;
use super::episode::Episode;

impl Controller {
    /// On a tick whose observation the filter took, in a swing before the hit (not the
    /// commit's own tick): the stroke aimed anew at the crossing now predicted, if that
    /// moved by more than `[hitting] reaim.moved` and the hit is more than `reaim.until`
    /// away.
    pub(super) fn maybe_reaim(&mut self, now: f64) {
        let reaim = self.config.hitting.reaim;
        let Episode::Swing(swing) = &self.state.episode else {
            return;
        };
        if !reaim.enabled
            || swing.first_tick
            || swing.hit_recorded
            || swing.hit_time - now <= reaim.until
        {
            return;
        }
        let (aimed, aimed_time) = (swing.aimed, swing.hit_time);
        let Some(estimate) = self.filter.estimate() else {
            return;
        };
        let moved = |crossing: &Crossing| {
            (crossing.position - Vector3::from(aimed)).norm()
                + (crossing.time - aimed_time).abs() * crossing.velocity.norm()
        };
        let moved_away = self
            .predictor
            .hitting_mean(&estimate, self.config.hitting.plane_x)
            .filter(|crossing| {
                moved(crossing) >= reaim.moved
                    && crossing.time - now > reaim.until
                    && self.reachable(crossing)
            });
        if let Some(crossing) = moved_away {
            self.reaim(now, &crossing);
        }
    }

    /// The stroke aimed at `crossing`: the policy's θ for the new state (the commit's
    /// exploration kept), the ProMP conditioned on its ρ with the hit at the new crossing
    /// time, and the difference from the setpoint the old stroke gives now handed over
    /// until the hit. A stroke that cannot be aimed anew plays on as it was.
    fn reaim(&mut self, now: f64, crossing: &Crossing) {
        let Episode::Swing(mut swing) = self.state.episode else {
            return;
        };
        let t = self.stroke_time(&swing, now);
        let (mut old_q, mut old_qd, mut scratch) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
        self.stroke_setpoint(&swing, t, &mut old_q, &mut old_qd, &mut scratch);
        // The hit stays at the stroke's hit phase: the stroke stretches or shrinks to it.
        let horizon = crossing.time - swing.start;
        let duration = horizon / self.hit_phase;
        let aimed = self
            .committer
            .reaim(crossing, horizon, self.state.target, duration);
        match aimed {
            Ok(weights) if weights.iter().all(|w| w.is_finite()) => {
                self.trajectory.set(weights, duration);
            }
            _ => {
                self.state.episode = Episode::Swing(swing);
                return;
            }
        }
        swing.duration = duration;
        swing.hit_time = crossing.time;
        swing.aimed = crossing.position.into();
        swing.handover = Handover::NONE;
        let (mut q, mut qd) = ([0.0; DOF], [0.0; DOF]);
        self.stroke_setpoint(&swing, t, &mut q, &mut qd, &mut scratch);
        swing.handover = Handover {
            start: t,
            // Faded out by the hit in the stroke's time, which runs the lead ahead.
            span: crossing.time - swing.start - t,
            position: std::array::from_fn(|j| old_q[j] - q[j]),
            velocity: std::array::from_fn(|j| old_qd[j] - qd[j]),
        };
        let report = &mut swing.report;
        report.context = self.committer.context;
        report.theta.copy_from_slice(&self.committer.theta);
        report.rho.copy_from_slice(&self.committer.rho);
        report.predicted_time_ns = to_ns(crossing.time);
        report.predicted_position = crossing.position.into();
        self.state.episode = Episode::Swing(swing);
        self.state.ignore_until = crossing.time + self.config.episode.hit_window;
        self.state.counts.reaims += 1;
    }
}
