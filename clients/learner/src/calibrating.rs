//! `rally learn --online --algo calibrate`: the model's unknowns calibrated from the
//! landings rallyd judges, the prior re-planned in the calibrated model.
//!
//! Every landed episode is a trial of the world: the ball's state, the θ rallyd played
//! and where its tracker saw the ball land, whatever policy played it. Once
//! [`CALIBRATE_AT`] landings are in, the restitution, friction, racket mounting and drag
//! that predict them best are found ([`rally_core::hitting::calibrate`]), the
//! contact-aware prior plans its strokes in that model and is fitted on the policy's
//! features anew, as `rally learn --algo model` fits the shipped one, and pushed; the
//! aim's correction ([`crate::aiming`]) then takes out what the calibrated model still
//! gets wrong (with `--algo replan` it does not: the calibration alone). The calibration
//! is repeated on all landings at each count in the list. Calibrating and fitting take
//! a while (the fit plans thousands of strokes): they run on a thread of their own, and
//! the aim goes on learning from the balls played meanwhile.

use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::anyhow;
use rally_core::hitting::{AimFit, CalibrationFit, HittingTask, Trial, calibrate};
use rally_core::policy::GaussianPolicy;

use crate::aiming;
use crate::config::LearnConfig;
use crate::online::Episode;
use crate::prior::prior_policy;
use crate::run::{Args, task};
use rally_program::failure::Failure;

/// The landings after which the model is calibrated and its prior re-planned.
pub const CALIBRATE_AT: [usize; 2] = [30, 100];

/// A re-plan under way: the policy it comes to (None: no calibration came out).
type Replanning = JoinHandle<Result<Option<GaussianPolicy>, Failure>>;

/// `--algo calibrate`, the aim corrected on the re-planned prior with `aiming`; or with
/// None `--algo replan`, the aim left as asked (the calibration alone).
pub fn run(args: &Args, config: &LearnConfig, aiming: Option<AimFit>) -> Result<(), Failure> {
    let base = aiming::base(args)?;
    let task = Arc::new(task(config)?);
    let features = base.feature_count();
    let mut due = CALIBRATE_AT.iter().copied().peekable();
    let mut pending: Option<Replanning> = None;
    aiming::correct(args, base, aiming, |landed: &[Episode]| {
        if let Some(done) = pending.take_if(|p| p.is_finished()) {
            return done
                .join()
                .map_err(|_| Failure::Failed(anyhow!("the re-plan's thread panicked")))?;
        }
        if pending.is_some() || due.next_if(|&at| landed.len() >= at).is_none() {
            return Ok(None);
        }
        let trials: Vec<Trial> = landed
            .iter()
            .filter_map(|e| {
                Some(Trial {
                    context: e.context,
                    theta: e.theta,
                    landing: e.landing?,
                })
            })
            .collect();
        let (task, config, seed) = (Arc::clone(&task), config.clone(), args.seed);
        pending = Some(std::thread::spawn(move || {
            replan(&task, &config, &trials, features, seed)
        }));
        Ok(None)
    })
}

/// The model calibrated on `trials` and its prior re-planned in it, fitted on `features`
/// RFFs (None: no calibration came out, and the model stays).
fn replan(
    task: &HittingTask,
    config: &LearnConfig,
    trials: &[Trial],
    features: usize,
    seed: u64,
) -> Result<Option<GaussianPolicy>, Failure> {
    let calibrated = match calibrate(task, trials, &CalibrationFit::default()) {
        Ok(calibrated) => calibrated,
        Err(e) => {
            rally_program::errln!("rally learn: {e}; the model stays");
            return Ok(None);
        }
    };
    let w = &calibrated.world;
    let [before, after] = calibrated.median_error;
    rally_program::errln!(
        "rally learn: calibrated on {} landings: restitution × {:.3}, friction × {:.2}, \
         tilt ({:.2}, {:.2}, {:.2})°, offset ({:.1}, {:.1}, {:.1}) mm, drag × {:.3}; the \
         model's landings {before:.3} m → {after:.3} m off (median); re-planning the prior",
        calibrated.trials,
        w.racket_restitution_factor,
        w.racket_friction_factor,
        w.racket_tilt_deg[0],
        w.racket_tilt_deg[1],
        w.racket_tilt_deg[2],
        1e3 * w.racket_offset_m[0],
        1e3 * w.racket_offset_m[1],
        1e3 * w.racket_offset_m[2],
        w.drag_factor,
    );
    let planner = task
        .replanned(w)
        .map_err(|e| Failure::Failed(anyhow!("the calibrated model: {e}")))?;
    let (policy, fit) = prior_policy(&planner, config, features, seed);
    rally_program::errln!("rally learn: the re-planned prior: {}", fit.edge_choice());
    Ok(Some(policy))
}
