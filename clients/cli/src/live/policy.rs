//! `rally policy push FILE`: pushes a hitting policy (a GaussianPolicy as JSON) to the
//! running rallyd and prints its answer: exit 0 when accepted, 3 when rejected.

use std::io::Write;
use std::path::PathBuf;

use anyhow::anyhow;
use rally_ipc::messages::{PolicyAnswer, PolicyMessage};
use rally_ipc::services;

use super::link::{Link, RemoteArgs};
use rally_ipc::ask;
use rally_program::failure::Failure;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Push a policy file (a GaussianPolicy as JSON) to rallyd.
    Push {
        file: PathBuf,
        /// Wait this long for the answer, s.
        #[arg(long, default_value_t = 2.0)]
        timeout: f64,
        #[command(flatten)]
        remote: RemoteArgs,
    },
}

pub fn run(command: &Command) -> Result<(), Failure> {
    let Command::Push {
        file,
        timeout,
        remote,
    } = command;
    let policy = rally_program::policy_file::read(file)?;
    let message = PolicyMessage::from_policy(&policy)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", file.display())))?;
    let answer = push_via(&Link::open(remote, "rally-policy")?, &message, *timeout)?;
    let mut out = std::io::stdout().lock();
    if answer.is_accepted() {
        writeln!(out, "accepted: policy version {}", answer.version)?;
        Ok(())
    } else {
        writeln!(
            out,
            "rejected: {} (version {} keeps running)",
            answer.reason(),
            answer.version
        )?;
        Err(Failure::Rejected(anyhow!("{}", answer.reason())))
    }
}

/// Sends `message` to rallyd's policy slot through `link` (this domain or a remote
/// stack) and waits for the answer; a bridge's refusal is a rejection.
pub fn push_via(
    link: &Link,
    message: &PolicyMessage,
    timeout: f64,
) -> Result<PolicyAnswer, Failure> {
    link.ask(&services::POLICY, *message, timeout, "pushing the policy")
}

/// Sends `message` to rallyd's policy slot from a node of the caller's (and so its
/// iceoryx2 domain) and waits for the answer.
pub fn push_from(
    node: &rally_ipc::Node,
    message: &PolicyMessage,
    timeout: f64,
) -> Result<PolicyAnswer, Failure> {
    ask(
        node,
        &services::POLICY,
        *message,
        timeout,
        "pushing the policy",
    )
}
