//! The bridge's Zenoh sessions, one per door. They are separate sessions with scouting
//! off, so nothing that reaches the open door is routed to the authenticated one: a
//! peer's door is the door it connected through.
//!
//! The open door is read-only, held by Zenoh's access control on the bridge's own
//! session: of what peers send, only subscriptions and queries to this stack's keys come
//! in (a query for a command is answered with its refusal); a peer's publications,
//! queryables and replies are denied at the door, so the bridge relays no one's samples
//! or answers to anyone — a replayed telemetry sample or a fake policy service at the
//! open door reaches no one.

use std::path::Path;

use zenoh::{Config, Session, Wait};

use crate::config::{AuthenticatedDoor, OpenDoor};

/// A door that could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("opening the {door} door: {reason}")]
pub struct DoorError {
    pub door: &'static str,
    pub reason: String,
}

fn error(door: &'static str) -> impl Fn(zenoh::Error) -> DoorError {
    move |e| DoorError {
        door,
        reason: e.to_string(),
    }
}

/// A peer session that finds no one by itself: it listens and connects where it is told.
fn base(door: &'static str, listen: &[String], connect: &[String]) -> Result<Config, DoorError> {
    let mut config = Config::default();
    let json = |list: &[String]| {
        let quoted: Vec<String> = list.iter().map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    for (key, value) in [
        ("mode", "\"peer\"".to_owned()),
        ("listen/endpoints", json(listen)),
        ("connect/endpoints", json(connect)),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("scouting/gossip/enabled", "false".to_owned()),
    ] {
        config.insert_json5(key, &value).map_err(error(door))?;
    }
    Ok(config)
}

/// The bridge's open door for `stack`: read-only (see the module's docs).
pub fn open_door(door: &OpenDoor, stack: &str) -> Result<Session, DoorError> {
    let mut config = base("open", &door.listen, &door.connect)?;
    config
        .insert_json5("access_control", &read_only(stack))
        .map_err(error("open"))?;
    zenoh::open(config).wait().map_err(error("open"))
}

/// A client's session through a bridge's open door: it listens nowhere and takes what
/// the bridge sends.
pub fn open_client(connect: &str) -> Result<Session, DoorError> {
    let config = base("open", &[], &[connect.to_owned()])?;
    zenoh::open(config).wait().map_err(error("open"))
}

/// Zenoh's access control for a read-only door of `stack`: out go this stack's samples,
/// its queryables and its replies; in come only subscriptions and queries.
fn read_only(stack: &str) -> String {
    let keys = format!("[{:?}]", format!("rally/{stack}/**"));
    format!(
        r#"{{
            enabled: true,
            default_permission: "deny",
            rules: [
                {{ id: "out", permission: "allow", flows: ["egress"],
                   messages: ["put", "reply", "declare_queryable"], key_exprs: {keys} }},
                {{ id: "in", permission: "allow", flows: ["ingress"],
                   messages: ["declare_subscriber", "query"], key_exprs: {keys} }},
            ],
            subjects: [{{ id: "anyone" }}],
            policies: [{{ rules: ["out", "in"], subjects: ["anyone"] }}],
        }}"#
    )
}

/// Mutual TLS: this side shows its certificate, and takes only peers whose certificate
/// the lab's CA signed.
pub fn authenticated_door(door: &AuthenticatedDoor) -> Result<Session, DoorError> {
    let mut config = base("authenticated", &door.listen, &door.connect)?;
    for file in [&door.ca, &door.certificate, &door.key] {
        readable(file)?;
    }
    let path = |file: &Path| format!("{:?}", file.to_string_lossy());
    for (key, value) in [
        ("transport/link/tls/root_ca_certificate", path(&door.ca)),
        (
            "transport/link/tls/listen_certificate",
            path(&door.certificate),
        ),
        ("transport/link/tls/listen_private_key", path(&door.key)),
        (
            "transport/link/tls/connect_certificate",
            path(&door.certificate),
        ),
        ("transport/link/tls/connect_private_key", path(&door.key)),
        ("transport/link/tls/enable_mtls", "true".to_owned()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(error("authenticated"))?;
    }
    zenoh::open(config).wait().map_err(error("authenticated"))
}

/// A missing certificate named as such, not as a TLS failure later.
fn readable(file: &Path) -> Result<(), DoorError> {
    std::fs::metadata(file).map(|_| ()).map_err(|e| DoorError {
        door: "authenticated",
        reason: format!("{}: {e}", file.display()),
    })
}

/// The network key of `service` (an iceoryx2 name, `rally/daemon/episodes`) of `stack`:
/// `rally/<stack>/daemon/episodes`.
pub fn key(stack: &str, service: &str) -> String {
    let within = service.strip_prefix("rally/").unwrap_or(service);
    format!("rally/{stack}/{within}")
}
