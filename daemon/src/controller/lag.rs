//! How late the arm follows rallyd's setpoints, learned from its own swings, and the lead
//! that plays the strokes that much early (`[control] lead_commands`).
//!
//! A command path — bus, drives, the motors' servo — puts the arm at time t where the
//! setpoint of t − d asked for it. The strokes are planned for the racket to be at the
//! ball at the hitting time; played d late, the racket meets a ball that has moved on,
//! and a stiff servo chasing a late fast stroke saturates its motors. So each swing's
//! approach to the hit compares the measured joints with the setpoints sent one, two, …
//! ticks before: the lag is the shift that fits them best (a parabola through the
//! nearest three shifts gives the fraction of a tick). The lead is the median of the
//! last swings' lags, changed only between swings: a stroke under way keeps its timing.
//!
//! The lag is measured against what was sent, not against the plan, so leading by it
//! leaves it unchanged: the estimate does not chase its own correction.

use rally_core::estimation::window::Window;
use rally_core::robot::DOF;

/// Shifts tried, in ticks: up to 64 ms at 500 Hz, beyond any command path a stroke can
/// be played through.
const MAX_LAG_TICKS: usize = 32;

/// Swings whose lags the lead is the median of.
const SWINGS: usize = 7;

/// A swing's approach must give this many measured ticks to tell its lag (a stroke's
/// approach is 0.3–0.6 s: 150–300 ticks).
const MIN_TICKS: u32 = 50;

/// The best shift must fit better than its neighbours by this much, rad² per tick: else
/// the arm did not move enough for its lag to show (a swing that barely left rest).
const MIN_CONTRAST: f64 = 1e-10;

pub struct CommandLag {
    period: f64,
    lead_commands: bool,
    /// The setpoints' q of the last ticks, oldest first.
    sent: Window<[f64; DOF], MAX_LAG_TICKS>,
    /// This swing's Σ‖q_measured − q_sent(k + 1 ticks before)‖² per shift k.
    errors: [f64; MAX_LAG_TICKS],
    ticks: u32,
    /// The joint state last measured (a state seen twice is counted once).
    last_sequence: u64,
    /// The last swings' lags, s, and how many swings have told one in all.
    recent: Window<f64, SWINGS>,
    swings: usize,
    /// Their median (NaN before the first).
    lag: f64,
}

impl CommandLag {
    /// Ticks `period` s apart; `lead_commands`: whether strokes are played the lag early
    /// (false: it is only measured).
    pub fn new(period: f64, lead_commands: bool) -> Self {
        Self {
            period,
            lead_commands,
            sent: Window::default(),
            errors: [0.0; MAX_LAG_TICKS],
            ticks: 0,
            last_sequence: u64::MAX,
            recent: Window::default(),
            swings: 0,
            lag: f64::NAN,
        }
    }

    /// The arm's lag behind the setpoints, s (NaN before a swing has told it).
    pub fn lag(&self) -> f64 {
        self.lag
    }

    /// Swings the lag is learned from, in all.
    pub fn swings(&self) -> usize {
        self.swings
    }

    /// How far ahead of the plan a stroke's setpoints are played, s.
    pub fn lead(&self) -> f64 {
        if self.lead_commands && self.lag.is_finite() {
            self.lag
        } else {
            0.0
        }
    }

    /// The setpoint sent this tick.
    pub fn sent(&mut self, q: &[f64; DOF]) {
        self.sent.push(*q);
    }

    /// The arm as measured (joint state `sequence`), on a tick of a swing's approach to
    /// the hit, before this tick's setpoint is sent.
    pub fn measured(&mut self, sequence: u64, q: &[f64; DOF]) {
        if sequence == self.last_sequence || self.sent.len() < MAX_LAG_TICKS {
            return;
        }
        self.last_sequence = sequence;
        // Newest first: shift k is the setpoint sent k + 1 ticks ago.
        for (error, sent) in self.errors.iter_mut().zip(self.sent.iter().rev()) {
            *error += q
                .iter()
                .zip(sent)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        }
        self.ticks += 1;
    }

    /// The swing's approach is over: its lag, if it told one, joins the last swings'.
    pub fn swing_ended(&mut self) {
        if let Some(lag) = self.swing_lag() {
            self.recent.push(lag);
            self.swings += 1;
            self.lag = self.recent.median().unwrap_or(f64::NAN);
        }
        self.restart_swing();
    }

    /// A fault or a hold broke the stream of setpoints: what was sent before it, and the
    /// swing under way, say nothing of the lag.
    pub fn interrupt(&mut self) {
        self.sent.clear();
        self.restart_swing();
    }

    fn restart_swing(&mut self) {
        self.errors = [0.0; MAX_LAG_TICKS];
        self.ticks = 0;
    }

    /// The shift that fits this swing best, s: the least error's tick refined by the
    /// parabola through it and its neighbours (at the newest setpoint, one period: the
    /// least a tick-by-tick comparison tells); None when the swing told too little or its
    /// best fit lies at the end of the shifts tried.
    fn swing_lag(&self) -> Option<f64> {
        if self.ticks < MIN_TICKS {
            return None;
        }
        let (best, _) = self
            .errors
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))?;
        if best + 1 >= MAX_LAG_TICKS {
            return None;
        }
        let at = |k: usize| self.errors[k] / f64::from(self.ticks);
        let after = at(best + 1);
        // No shift before the newest: the arm cannot be where it was not yet sent.
        let before = if best == 0 { after } else { at(best - 1) };
        let curvature = before - 2.0 * at(best) + after;
        if before.min(after) - at(best) < MIN_CONTRAST || curvature <= 0.0 {
            return None;
        }
        let fraction = (0.5 * (before - after) / curvature).clamp(-0.5, 0.5);
        let ticks = (best as f64 + fraction).max(0.0) + 1.0;
        Some(ticks * self.period)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two joints swinging, measured `lag` s behind what was sent, for `ticks` ticks from
    /// the estimator's last.
    fn swing_lagging(lag: f64, estimator: &mut CommandLag, ticks: usize) {
        let period = 0.002;
        let q = |t: f64| {
            let mut q = [0.0; DOF];
            q[0] = (4.0 * t).sin();
            q[3] = 0.5 * (3.0 * t).cos();
            q
        };
        let first = estimator.last_sequence.wrapping_add(1);
        for k in first..first + ticks as u64 {
            let t = k as f64 * period;
            estimator.measured(k, &q(t - lag));
            estimator.sent(&q(t));
        }
        estimator.swing_ended();
    }

    #[test]
    fn a_pure_delay_is_told_to_a_fraction_of_a_tick() {
        for lag in [0.002, 0.0047, 0.010, 0.0213] {
            let mut estimator = CommandLag::new(0.002, true);
            swing_lagging(lag, &mut estimator, 300);
            // A sinusoid delayed by a fraction of a tick is not the parabola the
            // refinement assumes: a tenth of a tick is what it gives.
            assert!(
                (estimator.lag() - lag).abs() < 0.0002,
                "lag {lag}: told {}",
                estimator.lag()
            );
            assert_eq!(estimator.lead(), estimator.lag());
        }
    }

    #[test]
    fn the_lead_is_the_median_of_the_last_swings_and_off_when_asked() {
        let mut estimator = CommandLag::new(0.002, false);
        for lag in [0.008, 0.008, 0.030, 0.008] {
            swing_lagging(lag, &mut estimator, 300);
        }
        assert!((estimator.lag() - 0.008).abs() < 0.0002);
        assert_eq!(estimator.swings(), 4);
        assert_eq!(estimator.lead(), 0.0);
    }

    #[test]
    fn a_swing_too_short_or_too_still_tells_nothing() {
        let mut estimator = CommandLag::new(0.002, true);
        swing_lagging(0.01, &mut estimator, 60);
        assert!(estimator.lag().is_nan() && estimator.lead() == 0.0);
        let mut still = CommandLag::new(0.002, true);
        for k in 0..300 {
            still.measured(k, &[0.1; DOF]);
            still.sent(&[0.1; DOF]);
        }
        still.swing_ended();
        assert_eq!(still.swings(), 0);
    }

    #[test]
    fn a_lag_beyond_the_shifts_tried_is_not_taken_for_the_longest() {
        let mut estimator = CommandLag::new(0.002, true);
        swing_lagging(0.2, &mut estimator, 300);
        assert_eq!(estimator.swings(), 0);
    }
}
