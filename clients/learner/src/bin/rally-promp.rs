//! `rally-promp` (run as `rally promp`): synthetic demonstrations, fitting a ProMP,
//! conditioning it on a hitting via point, and its figures.

use std::process::ExitCode;

fn main() -> ExitCode {
    rally_program::entry::main(|command: rally_learner::promp::Command| {
        rally_learner::promp::run(&command)
    })
}
