//! What the bridge counts, and the lines it logs: the first refusals and malformed
//! payloads, then one in a thousand of each, so that a flood cannot fill the disk (the
//! counts in the status stay exact).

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
        let n = self.status.refused;
        if logged(n) {
            eprintln!(
                "rally-bridge: refused a {what} through the {door} door ({n} refused so far): {reason}"
            );
        }
    }

    pub fn malformed(&mut self, error: &Malformed, key: &str) {
        self.status.malformed += 1;
        let n = self.status.malformed;
        if logged(n) {
            eprintln!("rally-bridge: dropped {n}. malformed payload on {key}: {error}");
        }
    }
}

/// Whether the `n`-th of a kind of event gets a line: the first 20, then every 1000th.
fn logged(n: u64) -> bool {
    n <= 20 || n.is_multiple_of(1000)
}

impl Default for Counts {
    fn default() -> Self {
        Self::new()
    }
}
