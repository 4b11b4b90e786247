//! `rally policy push FILE`: pushes a hitting policy (a GaussianPolicy as JSON) to the
//! running rallyd and prints its answer: exit 0 when accepted, 3 when rejected.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, anyhow};
use iceoryx2::prelude::*;
use rally_core::ipc::policy::{PolicyAnswer, PolicyMessage};
use rally_core::ipc::services;
use rally_core::policy::GaussianPolicy;

use super::{ipc_failure, node, poll};
use crate::failure::Failure;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Push a policy file (a GaussianPolicy as JSON) to rallyd.
    Push {
        file: PathBuf,
        /// Wait this long for the answer, s.
        #[arg(long, default_value_t = 2.0)]
        timeout: f64,
    },
}

pub fn run(command: &Command) -> Result<(), Failure> {
    let Command::Push { file, timeout } = command;
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("reading {}", file.display()))
        .map_err(Failure::BadInput)?;
    let policy: GaussianPolicy = serde_json::from_str(&text)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", file.display())))?;
    let message = PolicyMessage::from_policy(&policy)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", file.display())))?;
    let answer = push(&message, *timeout)?;
    let mut out = std::io::stdout().lock();
    if answer.accepted == 1 {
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

/// Sends `message` to rallyd's policy slot and waits for the answer.
pub fn push(message: &PolicyMessage, timeout: f64) -> Result<PolicyAnswer, Failure> {
    push_from(&node("rally-policy")?, message, timeout)
}

/// [`push`] from a node of the caller's (and so its iceoryx2 domain).
pub fn push_from(
    node: &super::IpcNode,
    message: &PolicyMessage,
    timeout: f64,
) -> Result<PolicyAnswer, Failure> {
    let name: ServiceName = services::POLICY
        .try_into()
        .map_err(|e| ipc_failure("service name")(&e))?;
    let client = node
        .service_builder(&name)
        .request_response::<PolicyMessage, PolicyAnswer>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| ipc_failure("opening the policy service")(&e))?
        .client_builder()
        .create()
        .map_err(|e| ipc_failure("policy client")(&e))?;
    let pending = client
        .send_copy(*message)
        .map_err(|e| ipc_failure("pushing the policy")(&e))?;
    poll(Duration::from_secs_f64(timeout.max(0.0)), || {
        pending
            .receive()
            .map(|a| a.map(|a| *a))
            .map_err(|e| ipc_failure("the answer")(&e))
    })?
    .ok_or_else(|| {
        Failure::Failed(anyhow!(
            "rallyd did not answer within {timeout} s: is it running?"
        ))
    })
}
