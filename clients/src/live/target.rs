//! `rally target X Y`: tells the running rallyd where to return the balls, τ_des on the
//! floor, from its next commit on, and prints its answer: exit 0 when accepted, 3 when
//! refused. The policy must have learnt τ_des in its state over a region
//! (`[task] target_spread`) for a new target to change its strokes.

use std::io::Write;
use std::time::Duration;

use anyhow::anyhow;
use iceoryx2::prelude::*;
use rally_core::hitting::MAX_TARGET;
use rally_core::ipc::messages::{TargetAnswer, TargetRequest};
use rally_core::ipc::services;

use super::{IpcNode, ipc_failure, node, poll};
use crate::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// τ_des, x on the floor, world, m.
    #[arg(allow_negative_numbers = true)]
    x: f64,
    /// τ_des, y on the floor, world, m.
    #[arg(allow_negative_numbers = true)]
    y: f64,
    /// Wait this long for the answer, s.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let answer = set_target(&node("rally-target")?, [args.x, args.y], args.timeout)?;
    let [x, y] = answer.target;
    let mut out = std::io::stdout().lock();
    if answer.accepted == 1 {
        writeln!(
            out,
            "accepted: balls go back to ({x}, {y}) m from the next commit"
        )?;
        Ok(())
    } else {
        let reason = format!(
            "τ_des ({}, {}) must be finite, x and y within {MAX_TARGET} m",
            args.x, args.y
        );
        writeln!(out, "rejected: {reason} (rallyd keeps ({x}, {y}) m)")?;
        Err(Failure::Rejected(anyhow!(reason)))
    }
}

/// Sends τ_des to rallyd from `node` and waits for the answer.
pub fn set_target(node: &IpcNode, target: [f64; 2], timeout: f64) -> Result<TargetAnswer, Failure> {
    let name: ServiceName = services::TARGET
        .try_into()
        .map_err(|e| ipc_failure("service name")(&e))?;
    let client = node
        .service_builder(&name)
        .request_response::<TargetRequest, TargetAnswer>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| ipc_failure("opening the target service")(&e))?
        .client_builder()
        .create()
        .map_err(|e| ipc_failure("target client")(&e))?;
    let pending = client
        .send_copy(TargetRequest { target })
        .map_err(|e| ipc_failure("sending the target")(&e))?;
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
