//! rally's learner, behind two programs:
//!
//! - `rally-learn` (run as `rally learn`) learns the hitting policy — the
//!   meta-parameters of the hitting ProMP for every incoming ball (thesis ch. 5.3) — on
//!   the fast kinematic task, with the policy-search library: checkpoints, a learning
//!   curve (Fig. 5.6), a final evaluation of the policy's mean on fresh throws, and
//!   optionally a push to the running rallyd; or, with `--online`, learns from the
//!   episodes the running rallyd plays;
//! - `rally-promp` (run as `rally promp`): synthetic demonstrations, fitting the ProMP
//!   the strokes come from, conditioning it, and its figures ([`promp`]).

mod aiming;
mod calibrating;
pub mod config;
mod evaluation;
mod online;
mod prior;
pub mod promp;
mod run;

pub use evaluation::{evaluate, mean_actions, mean_strokes};
pub use run::{Args, default_features, fresh_policy, fresh_trainer, learn, task};

use rally_program::failure::Failure;

/// `rally learn`: on the fast kinematic task, or with `--online` from the episodes of the
/// running rallyd.
pub fn run(args: &Args) -> Result<(), Failure> {
    let config = config::LearnConfig::load(args.config.as_deref())?;
    if args.online {
        online::run(args, &config)
    } else {
        run::offline(args, &config)
    }
}
