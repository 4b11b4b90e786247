//! `rally-bridge [--config FILE]` (run as `rally bridge`): forwards the services
//! config/bridge.toml names between this domain (RALLY_IOX2_PREFIX) and Zenoh, until
//! SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use rally_bridge::{Bridge, BridgeConfig};

#[derive(Debug, Parser)]
#[command(
    name = "rally-bridge",
    version,
    about = "rally's services beyond one machine, through Zenoh"
)]
struct Args {
    /// The bridge's config: its doors and which services cross which way; the defaults
    /// (config/bridge.toml: telemetry, episodes and observations out at
    /// tcp/127.0.0.1:7447, no command in) without it.
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Zenoh's own lines: warnings, and each TLS connection accepted or refused (with
    // why: no certificate, one the lab's CA did not sign), the refused ones counted.
    // RUST_LOG overrides.
    rally_bridge::handshakes::init_log("warn,zenoh_link_tls=debug");
    let config = match &args.config {
        Some(path) => BridgeConfig::load(path),
        None => Ok(BridgeConfig::default()),
    };
    let config = match config {
        Ok(config) => config,
        Err(e) => {
            eprintln!("rally-bridge: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        eprintln!("rally-bridge: {e}");
        return ExitCode::from(1);
    }
    let bridge = rally_ipc::open_node("rally-bridge")
        .map_err(rally_bridge::BridgeError::from)
        .and_then(|node| Bridge::open(config, node));
    let mut bridge = match bridge {
        Ok(bridge) => bridge,
        Err(e) => {
            eprintln!("rally-bridge: {e}");
            return ExitCode::from(1);
        }
    };
    eprintln!("rally-bridge: ready: {}", bridge.describe());
    bridge.run(&stop);
    let status = bridge.status();
    let (ipc_errors, network_errors) = bridge.errors();
    eprintln!(
        "rally-bridge: stopped: {} exported, {} imported, {} answered, {} unanswered, {} refused, {} malformed; {ipc_errors} IPC and {network_errors} network errors",
        status.exported,
        status.imported,
        status.answered,
        status.unanswered,
        status.refused,
        status.malformed
    );
    ExitCode::SUCCESS
}
