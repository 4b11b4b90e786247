//! What the bridge says of itself (`rally/bridge/status`): who is connected through which
//! door, and what it refused.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Peers a status names; more are counted, not named.
pub const BRIDGE_PEERS: usize = 8;

/// bridge → operator, twice a second.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::BridgeStatus")]
#[repr(C)]
pub struct BridgeStatus {
    /// Strictly increasing, one per status.
    pub sequence: u64,
    /// Peers connected through the open door and through the authenticated (TLS) one.
    pub open_peers: u32,
    /// Peers connected through the authenticated (TLS) door.
    pub authenticated_peers: u32,
    /// The first [`BRIDGE_PEERS`] peers' Zenoh ids, hex, zero-padded; authenticated ones
    /// first.
    pub peers: [[u8; 32]; BRIDGE_PEERS],
    /// Commands refused: from a peer that did not authenticate, or not accepted here.
    pub refused: u64,
    /// TLS connections the authenticated door did not accept: no certificate, one the
    /// lab's CA did not sign, or none in time. A peer that keeps trying counts each time.
    pub refused_handshakes: u64,
    /// Samples sent to the network and taken from it.
    pub exported: u64,
    /// Samples taken from the network and published here.
    pub imported: u64,
    /// Requests passed on and answered, either way; and those no one answered in time.
    pub answered: u64,
    /// Requests no one answered in time.
    pub unanswered: u64,
    /// Payloads from the network that did not decode as their service's message.
    pub malformed: u64,
}

impl BridgeStatus {
    /// A status with every count 0 and no peer.
    pub fn empty() -> Self {
        Self {
            sequence: 0,
            open_peers: 0,
            authenticated_peers: 0,
            peers: [[0; 32]; BRIDGE_PEERS],
            refused: 0,
            refused_handshakes: 0,
            exported: 0,
            imported: 0,
            answered: 0,
            unanswered: 0,
            malformed: 0,
        }
    }

    /// The named peers' ids, authenticated ones first.
    pub fn peer_ids(&self) -> impl Iterator<Item = &str> {
        let named = (self.open_peers + self.authenticated_peers) as usize;
        self.peers.iter().take(named.min(BRIDGE_PEERS)).map(|id| {
            let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
            core::str::from_utf8(&id[..end]).unwrap_or("?")
        })
    }
}
