//! `rally-learn` (run as `rally learn`): learns the hitting policy on the fast kinematic
//! task (thesis ch. 5.3), or online from the episodes the running rallyd plays.

use std::process::ExitCode;

fn main() -> ExitCode {
    rally_program::entry::main(|args: rally_learner::Args| rally_learner::run(&args))
}
