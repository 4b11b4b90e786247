//! `rally target X Y`: tells the running rallyd where to return the balls, τ_des on the
//! floor, from its next commit on, and prints its answer: exit 0 when accepted, 3 when
//! refused. The policy must have learnt τ_des in its state over a region
//! (`[task] target_spread`) for a new target to change its strokes.

use std::io::Write;

use anyhow::anyhow;
use rally_ipc::messages::{TargetAnswer, TargetRequest};
use rally_ipc::services;

use super::link::{Link, RemoteArgs};
use rally_ipc::{Node, ask};
use rally_program::failure::Failure;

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
    #[command(flatten)]
    remote: RemoteArgs,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let link = Link::open(&args.remote, "rally-target")?;
    let request = TargetRequest {
        target: [args.x, args.y],
    };
    let answer = link.ask(&services::TARGET, request, args.timeout, "setting τ_des")?;
    let [x, y] = answer.target;
    let mut out = std::io::stdout().lock();
    if answer.is_accepted() {
        writeln!(
            out,
            "accepted: balls go back to ({x}, {y}) m from the next commit"
        )?;
        Ok(())
    } else {
        let reason = answer.reason().to_owned();
        writeln!(out, "rejected: {reason} (rallyd keeps ({x}, {y}) m)")?;
        Err(Failure::Rejected(anyhow!(reason)))
    }
}

/// Sends τ_des to rallyd from `node` and waits for the answer.
pub fn set_target(node: &Node, target: [f64; 2], timeout: f64) -> Result<TargetAnswer, Failure> {
    ask(
        node,
        &services::TARGET,
        TargetRequest { target },
        timeout,
        "setting τ_des",
    )
}
