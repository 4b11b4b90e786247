//! What every rally program's `main` does, written once: the default SIGPIPE, options
//! that take a leading minus, the command's failure printed with its exit code, and the
//! sibling programs `rally` hands its heavier commands to.

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::anyhow;
use clap::Parser;

use crate::failure::Failure;

/// Parses `C` from the command line and runs `run` with it; a failure is printed as
/// "`<program>: <error>`" and ends the process with its exit code.
pub fn main<C: Parser>(run: impl FnOnce(C) -> Result<(), Failure>) -> ExitCode {
    // A reader that goes away (`rally episodes | head`) ends the command, as it ends any
    // Unix filter, instead of failing every later write.
    // SAFETY: restoring the default disposition of one signal, before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let command = lenient(C::command());
    let name = command.get_name().to_owned();
    let cli = match C::from_arg_matches(&command.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            crate::errln!("{name}: {:#}", failure.error());
            failure.exit_code()
        }
    }
}

/// Every option that takes a value takes one that starts with a minus — joint angles and
/// coordinates are negative half the time: `--q -1.0,0.5` as well as `--q=-1.0,0.5`.
pub fn lenient(command: clap::Command) -> clap::Command {
    command
        .mut_args(|arg| {
            if arg.get_action().takes_values() && !arg.is_positional() {
                arg.allow_hyphen_values(true)
            } else {
                arg
            }
        })
        .mut_subcommands(lenient)
}

/// Runs rally program `name`, found beside the running one, in this process's place
/// with `args`; returns only if it cannot be started.
pub fn exec(name: &str, args: &[OsString]) -> Result<(), Failure> {
    let program = sibling(name)?;
    let error = std::process::Command::new(&program).args(args).exec();
    Err(Failure::Failed(
        anyhow::Error::new(error).context(format!("starting {}", program.display())),
    ))
}

/// Rally program `name` in the running program's folder (cargo builds them all into
/// one), or an error that says how to build it.
pub fn sibling(name: &str) -> Result<PathBuf, Failure> {
    let here = std::env::current_exe()
        .map_err(|e| Failure::Failed(anyhow!("the running program's path: {e}")))?;
    let program = here.with_file_name(name);
    if program.is_file() {
        Ok(program)
    } else {
        Err(Failure::Failed(anyhow!(
            "{name} is not beside {} — build it: cargo build --release -p {}",
            here.display(),
            package_of(name)
        )))
    }
}

/// The workspace package that builds program `name`.
fn package_of(name: &str) -> &'static str {
    match name {
        "rally-demo" => "rally-demo",
        "rally-learn" | "rally-promp" => "rally-learner",
        "rally-exp" => "rally-experiments",
        "rally-tracker" => "rally-tracker",
        "rally-sim" => "rally-sim",
        "rallyd" => "rallyd",
        "rally-view" => "rally-view",
        _ => "rally-cli",
    }
}
