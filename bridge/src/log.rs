//! What the bridge counts, and the lines it logs: every refusal (each is a security
//! event), and the first malformed payloads (then one in a thousand, so a flood cannot
//! fill the disk).

use rally_ipc::messages::BridgeStatus;

use crate::codec::Malformed;

/// The counts [`BridgeStatus`] carries, and the bridge's own errors.
pub struct Counts {
    pub status: BridgeStatus,
    pub ipc_errors: u64,
    pub network_errors: u64,
}

impl Counts {
    pub fn new() -> Self {
        Self {
            status: BridgeStatus::empty(),
            ipc_errors: 0,
            network_errors: 0,
        }
    }

    pub fn refuse(&mut self, what: &str, door: &str, reason: &str) {
        self.status.refused += 1;
        eprintln!(
            "rally-bridge: refused a {what} through the {door} door ({} refused so far): {reason}",
            self.status.refused
        );
    }

    pub fn malformed(&mut self, error: &Malformed, key: &str) {
        self.status.malformed += 1;
        let n = self.status.malformed;
        if n <= 20 || n.is_multiple_of(1000) {
            eprintln!("rally-bridge: dropped {n}. malformed payload on {key}: {error}");
        }
    }
}

impl Default for Counts {
    fn default() -> Self {
        Self::new()
    }
}
