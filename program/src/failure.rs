//! How a command fails, and with which exit code.

use std::process::ExitCode;

/// A failed command: bad input from the user (exit 2, like a usage error), a failure of
/// the work itself (exit 1), or a refusal by the process asked (exit 3: a rejected
/// policy push).
#[derive(Debug)]
pub enum Failure {
    BadInput(anyhow::Error),
    Failed(anyhow::Error),
    Rejected(anyhow::Error),
}

impl Failure {
    pub fn bad_input(error: impl Into<anyhow::Error>) -> Self {
        Self::BadInput(error.into())
    }

    pub fn failed(error: impl Into<anyhow::Error>) -> Self {
        Self::Failed(error.into())
    }

    pub fn exit_code(&self) -> ExitCode {
        match self {
            Failure::BadInput(_) => ExitCode::from(2),
            Failure::Failed(_) => ExitCode::from(1),
            Failure::Rejected(_) => ExitCode::from(3),
        }
    }

    /// The same failure, saying what was being done.
    pub fn context(self, what: &'static str) -> Self {
        match self {
            Failure::BadInput(e) => Failure::BadInput(e.context(what)),
            Failure::Failed(e) => Failure::Failed(e.context(what)),
            Failure::Rejected(e) => Failure::Rejected(e.context(what)),
        }
    }

    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::BadInput(e) | Failure::Failed(e) | Failure::Rejected(e) => e,
        }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Self {
        Self::Failed(error)
    }
}

impl From<std::io::Error> for Failure {
    fn from(error: std::io::Error) -> Self {
        Self::Failed(error.into())
    }
}
