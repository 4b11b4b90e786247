//! The run's summary, made from the scoreboard: returns, landing errors against τ_des,
//! rallyd's own judgement, timing and faults; printed as a table or one JSON line.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::Args;
use crate::ball::Ball;
use crate::online;
use crate::play::Record;
use rally_cli::live::status::{command_lag, drag_prior};
use rally_program::failure::Failure;

/// The run's summary, also the `--json` line.
#[derive(Debug, Serialize)]
pub struct Summary {
    mode: &'static str,
    throws: usize,
    hits: usize,
    hit_rate: f64,
    /// Over the net and in the opponent's half, of all balls.
    returns: usize,
    return_rate: f64,
    /// Balls that touched the net.
    net: usize,
    committed: usize,
    /// Of the balls the sim saw hit: the share rallyd judged (from its tracker alone) as
    /// the sim did, returned or not; and the median distance of its judged landing from
    /// the sim's, m.
    judged_agree: f64,
    judged_landing_error_m: f64,
    /// Of the returned balls: the landing's distance from the ball's τ_des, m.
    mean_landing_error: f64,
    landing_error_median_m: f64,
    /// The share of returned balls within 20 cm and 50 cm of their τ_des.
    within_20cm: f64,
    within_50cm: f64,
    /// The least-squares slope of landing against τ_des, in x and in y (NaN with one
    /// target).
    slope_x: f64,
    slope_y: f64,
    mean_cost: f64,
    /// The drag prior rallyd started its last track from, mean and σ (1/m), and how many
    /// balls' tracks it was taken from (0: the estimator config's).
    drag_prior: [f64; 2],
    drag_prior_balls: u64,
    /// How late the arm followed rallyd's setpoints, s, as its swings told (null before
    /// one did; strokes are played that much early), and from how many swings.
    command_lag: f64,
    command_lag_swings: u64,
    commit_p99_us: f64,
    jitter_p99_us: f64,
    overruns: u64,
    faults: u64,
    /// The kinds of fault seen, by name.
    fault_names: Vec<&'static str>,
    policy: String,
    /// With `--online`: the learner, how the run learnt per 25 balls (by the sim's
    /// truth), the last 50 balls, and how many of its aims the learner took back.
    #[serde(skip_serializing_if = "Option::is_none")]
    online: Option<online::Learner>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub learning_curve: Vec<online::Window>,
    #[serde(skip_serializing_if = "Option::is_none")]
    last_50: Option<online::Window>,
    #[serde(skip_serializing_if = "Option::is_none")]
    taken_back: Option<usize>,
    out: PathBuf,
    seconds: f64,
}

/// The returned balls' landings against their τ_des: the pairs, and the distances
/// sorted.
pub struct Landings {
    pairs: Vec<([f64; 2], [f64; 2])>,
    pub errors: Vec<f64>,
}

impl Landings {
    pub fn of(balls: &[Ball]) -> Self {
        let pairs: Vec<([f64; 2], [f64; 2])> = balls
            .iter()
            .filter(|b| b.returned)
            .filter_map(|b| Some((b.target?, b.landing?)))
            .map(|(t, l)| (t, [l[0], l[1]]))
            .collect();
        let errors = sorted(pairs.iter().map(|(t, l)| (l[0] - t[0]).hypot(l[1] - t[1])));
        Self { pairs, errors }
    }

    /// The share of them within `limit` of τ_des, m.
    pub fn within(&self, limit: f64) -> f64 {
        self.errors.iter().filter(|e| **e <= limit).count() as f64 / self.errors.len().max(1) as f64
    }
}

impl Summary {
    pub fn new(
        args: &Args,
        balls: &[Ball],
        record: &Record,
        policy: String,
        out: &Path,
        started: Instant,
    ) -> Self {
        let count = |f: fn(&Ball) -> bool| balls.iter().filter(|b| f(b)).count();
        let share = |n: usize, of: usize| n as f64 / of.max(1) as f64;
        let (hits, returns) = (count(|b| b.hit), count(|b| b.returned));
        let landings = Landings::of(balls);
        let hit: Vec<&Ball> = balls.iter().filter(|b| b.hit).collect();
        let agree = hit
            .iter()
            .filter(|b| b.judged_returned == Some(b.returned))
            .count();
        let judged_errors = sorted(
            hit.iter()
                .filter_map(|b| Some((b.judged_landing?, b.landing?)))
                .map(|(j, l)| (j[0] - l[0]).hypot(j[1] - l[1])),
        );
        // Swings only: a ball let go has no cost (NaN: nothing was measured).
        let costs: Vec<f64> = balls
            .iter()
            .filter_map(|b| b.cost)
            .filter(|c| c.is_finite())
            .collect();
        let t = &record.last_telemetry;
        Summary {
            mode: args.mode(),
            throws: balls.len(),
            hits,
            hit_rate: share(hits, balls.len()),
            returns,
            return_rate: share(returns, balls.len()),
            net: count(|b| b.net),
            committed: count(|b| b.committed),
            judged_agree: share(agree, hit.len()),
            judged_landing_error_m: median(&judged_errors),
            mean_landing_error: mean(&landings.errors),
            landing_error_median_m: median(&landings.errors),
            within_20cm: landings.within(0.2),
            within_50cm: landings.within(0.5),
            slope_x: slope(landings.pairs.iter().map(|(t, l)| (t[0], l[0]))),
            slope_y: slope(landings.pairs.iter().map(|(t, l)| (t[1], l[1]))),
            mean_cost: mean(&costs),
            drag_prior: t.drag_prior,
            drag_prior_balls: t.drag_prior_balls,
            command_lag: t.command_lag,
            command_lag_swings: t.command_lag_swings,
            commit_p99_us: t.commit_p99_us,
            jitter_p99_us: t.jitter_p99_us,
            overruns: t.overruns,
            faults: record.faults,
            fault_names: rally_ipc::messages::faults::names(record.fault_flags).collect(),
            policy,
            online: args.online.then_some(args.learner),
            learning_curve: if args.online {
                online::learning_curve(balls)
            } else {
                Vec::new()
            },
            last_50: args.online.then(|| online::last(balls, 50)),
            taken_back: args.online.then(|| online::taken_back(out)),
            out: out.to_path_buf(),
            seconds: started.elapsed().as_secs_f64(),
        }
    }

    /// The summary on stdout: one JSON line, or a table (and the learning curve).
    pub fn print(&self, json: bool) -> Result<(), Failure> {
        let mut out = std::io::stdout().lock();
        if json {
            let line = serde_json::to_string(self).map_err(|e| Failure::Failed(e.into()))?;
            writeln!(out, "{line}")?;
            return Ok(());
        }
        for (name, value) in self.outcome_rows().into_iter().chain(self.timing_rows()) {
            writeln!(out, "{name:>22}  {value}")?;
        }
        self.print_learning(&mut out)?;
        writeln!(out, "\nfigures: {}", self.out.display())?;
        Ok(())
    }

    /// What the balls did.
    fn outcome_rows(&self) -> [(&'static str, String); 10] {
        let percent = |share: f64| format!("{:.0} %", 100.0 * share);
        [
            ("balls", self.throws.to_string()),
            ("hits", self.hits.to_string()),
            ("hit rate", format!("{:.1} %", 100.0 * self.hit_rate)),
            (
                "returned",
                format!(
                    "{} ({:.1} %: over the net and in)",
                    self.returns,
                    100.0 * self.return_rate
                ),
            ),
            ("into the net", self.net.to_string()),
            (
                "rallyd's judgement",
                format!(
                    "as the sim's for {} of hits; its landings {:.0} mm from the sim's (median)",
                    percent(self.judged_agree),
                    1e3 * self.judged_landing_error_m
                ),
            ),
            ("committed swings", self.committed.to_string()),
            (
                "landing error",
                format!(
                    "median {:.2} m, mean {:.2} m from τ_des (returns)",
                    self.landing_error_median_m, self.mean_landing_error
                ),
            ),
            (
                "within 20 / 50 cm",
                format!(
                    "{} / {}",
                    percent(self.within_20cm),
                    percent(self.within_50cm)
                ),
            ),
            (
                "slope to τ_des",
                if self.slope_x.is_finite() && self.slope_y.is_finite() {
                    format!("x {:.2}, y {:.2}", self.slope_x, self.slope_y)
                } else {
                    "– (one target: --targets draws one per ball)".into()
                },
            ),
        ]
    }

    /// What rallyd's loop did and learnt, and how long it all took.
    fn timing_rows(&self) -> [(&'static str, String); 8] {
        [
            ("mean cost (eq. 5.5)", format!("{:.2}", self.mean_cost)),
            (
                "rallyd's drag prior",
                drag_prior(self.drag_prior, self.drag_prior_balls),
            ),
            (
                "rallyd's command lag",
                command_lag(self.command_lag, self.command_lag_swings),
            ),
            (
                "commit latency p99",
                format!("{:.1} µs", self.commit_p99_us),
            ),
            (
                "loop jitter p99",
                if self.mode == "lockstep" {
                    "– (lockstep: no timer)".into()
                } else {
                    format!("{:.1} µs", self.jitter_p99_us)
                },
            ),
            ("overruns", self.overruns.to_string()),
            (
                "faults",
                if self.faults == 0 {
                    "0".into()
                } else {
                    format!("{} ({})", self.faults, self.fault_names.join(", "))
                },
            ),
            ("wall time", format!("{:.0} s", self.seconds)),
        ]
    }

    /// With `--online`: the learning curve per 25 balls and the last 50.
    fn print_learning(&self, out: &mut impl Write) -> Result<(), Failure> {
        let (Some(learner), Some(last)) = (self.online, self.last_50) else {
            return Ok(());
        };
        writeln!(
            out,
            "\nlearning online ({learner:?}; {} aims taken back), per 25 balls:",
            self.taken_back.unwrap_or(0)
        )?;
        writeln!(
            out,
            "{:>8} {:>9} {:>9} {:>10} {:>8}",
            "balls", "returned", "median", "within 20", "policy"
        )?;
        let rows = self.learning_curve.iter().map(|w| (w.balls.to_string(), w));
        for (balls, w) in rows.chain([("last 50".to_string(), &last)]) {
            writeln!(
                out,
                "{balls:>8} {:>8.0}% {:>7.2} m {:>9.0}% {:>8}",
                100.0 * w.return_rate,
                w.landing_error_median_m,
                100.0 * w.within_20cm,
                w.policy_version
            )?;
        }
        Ok(())
    }
}

fn sorted(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut values: Vec<f64> = values.collect();
    values.sort_by(f64::total_cmp);
    values
}

/// The middle of sorted `values` (the upper one of an even count; NaN when empty).
pub fn median(sorted: &[f64]) -> f64 {
    sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN)
}

fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        f64::NAN
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// The least-squares slope of y against x (NaN when x does not vary).
fn slope(points: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
    let n = points.clone().count() as f64;
    let (mx, my) = points
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if sxx > 1e-12 { sxy / sxx } else { f64::NAN }
}
