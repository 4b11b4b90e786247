//! config/bridge.toml: the doors the bridge listens at, and which services cross them in
//! which direction. By default nothing that commands the robot is taken from the network.

use std::path::{Path, PathBuf};

use rally_core::check::{self, Checked, Invalid, Validate};
use serde::{Deserialize, Serialize};

/// A pub-sub service that can cross.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Topic {
    /// rallyd's telemetry, 10 Hz.
    Telemetry,
    /// rallyd's episode reports, one per ball.
    Episodes,
    /// The tracker's ball observations, 120 Hz.
    Observations,
}

/// A request-response service that can cross: each commands the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Command {
    /// A new hitting policy.
    Policy,
    /// A new τ_des.
    Target,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// The stack this bridge speaks for: its services are `rally/<stack>/…` on the network.
    pub stack: String,
    /// The door anyone who reaches it may use, read-only: what is exported is seen there;
    /// every command that comes through it is refused, logged and counted, and nothing a
    /// peer publishes or answers there is taken or relayed.
    pub open: OpenDoor,
    /// The authenticated door: mutual TLS, only peers with a certificate of the lab's CA
    /// connect. Commands are taken through it alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub authenticated: Option<AuthenticatedDoor>,
    /// This domain's services published to the network.
    #[serde(default)]
    pub export: Vec<Topic>,
    /// Commands from the network this domain's rallyd answers (authenticated peers only).
    #[serde(default)]
    pub accept: Vec<Command>,
    /// Another stack's services published in this domain, as if local (the learner's or
    /// the operator's side); through the authenticated door only.
    #[serde(default)]
    pub import: Vec<Topic>,
    /// Commands in this domain sent on to another stack, answered by its rallyd through
    /// its bridge: the bridge serves them here as rallyd would; through the
    /// authenticated door only.
    #[serde(default)]
    pub forward: Vec<Command>,
    /// The stack `import` and `forward` talk to; `*`: every stack that answers (many
    /// stacks feeding one learner, docs/bridge.md).
    #[serde(default = "default_remote")]
    pub remote: String,
    /// How long a command waits for its answer, s.
    #[serde(default = "default_timeout")]
    pub timeout: f64,
    /// How long the bridge sleeps when nothing moved, s: the latency it adds against the
    /// wake-ups it costs the machine rallyd runs on (docs/bridge.md).
    #[serde(default = "default_poll")]
    pub poll: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenDoor {
    /// Zenoh endpoints to listen at (`tcp/127.0.0.1:7447`).
    #[serde(default)]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to.
    #[serde(default)]
    pub connect: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthenticatedDoor {
    /// `tls/…` endpoints to listen at and to connect to.
    #[serde(default)]
    pub listen: Vec<String>,
    #[serde(default)]
    pub connect: Vec<String>,
    /// The lab's CA certificate (PEM): a peer's certificate must be signed by it.
    pub ca: PathBuf,
    /// This bridge's certificate and private key (PEM), signed by the same CA.
    pub certificate: PathBuf,
    pub key: PathBuf,
}

fn default_remote() -> String {
    "wam".into()
}

fn default_timeout() -> f64 {
    2.0
}

fn default_poll() -> f64 {
    0.005
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            stack: "wam".into(),
            open: OpenDoor {
                listen: vec!["tcp/127.0.0.1:7447".into()],
                connect: Vec::new(),
            },
            authenticated: None,
            export: vec![Topic::Telemetry, Topic::Episodes, Topic::Observations],
            accept: Vec::new(),
            import: Vec::new(),
            forward: Vec::new(),
            remote: default_remote(),
            timeout: default_timeout(),
            poll: default_poll(),
        }
    }
}

/// A Zenoh key chunk: no wildcard, no separator, not empty.
fn stack_name(key: &str, name: &str) -> Checked {
    let bad = name.is_empty() || name.contains(['/', '*', '$', '?', '#']);
    if bad {
        return Err(Invalid::new(
            key,
            format!("{name:?}"),
            "must be a name without '/', '*', '$', '?' or '#'",
        ));
    }
    Ok(())
}

fn endpoints(key: &str, endpoints: &[String], protocol: &str) -> Checked {
    for (i, endpoint) in endpoints.iter().enumerate() {
        let ok = endpoint
            .strip_prefix(protocol)
            .and_then(|rest| rest.strip_prefix('/'))
            .is_some_and(|address| address.contains(':'));
        if !ok {
            return Err(Invalid::new(
                format!("{key}[{i}]"),
                format!("{endpoint:?}"),
                format!("must be a {protocol}/HOST:PORT endpoint"),
            ));
        }
    }
    Ok(())
}

impl Validate for BridgeConfig {
    fn validate(&self) -> Checked {
        stack_name("stack", &self.stack)?;
        if self.remote != "*" {
            stack_name("remote", &self.remote)?;
        }
        if !(0.01..=60.0).contains(&self.timeout) {
            return Err(Invalid::new(
                "timeout",
                check::number(self.timeout),
                "must be in [0.01, 60] s",
            ));
        }
        if !(0.0001..=0.1).contains(&self.poll) {
            return Err(Invalid::new(
                "poll",
                check::number(self.poll),
                "must be in [0.0001, 0.1] s",
            ));
        }
        endpoints("open.listen", &self.open.listen, "tcp")?;
        endpoints("open.connect", &self.open.connect, "tcp")?;
        if let Some(door) = &self.authenticated {
            endpoints("authenticated.listen", &door.listen, "tls")?;
            endpoints("authenticated.connect", &door.connect, "tls")?;
        } else {
            self.nothing_comes_in()?;
        }
        self.one_way()
    }
}

impl BridgeConfig {
    /// Without an authenticated door: the open door is read-only, so nothing is
    /// accepted, imported or forwarded.
    fn nothing_comes_in(&self) -> Checked {
        let incoming = [
            (
                "accept",
                format!("{:?}", self.accept),
                !self.accept.is_empty(),
            ),
            (
                "import",
                format!("{:?}", self.import),
                !self.import.is_empty(),
            ),
            (
                "forward",
                format!("{:?}", self.forward),
                !self.forward.is_empty(),
            ),
        ];
        if let Some((key, value, _)) = incoming.into_iter().find(|(_, _, named)| *named) {
            return Err(Invalid::new(
                key,
                value,
                "needs an [authenticated] door: the open door is read-only, and \
                 nothing comes in — no command, no observation, no other stack's \
                 samples — but from peers that authenticate",
            ));
        }
        Ok(())
    }

    /// Every service and command crosses once, one way, and to another stack.
    fn one_way(&self) -> Checked {
        for (key, list) in [("import", &self.import), ("export", &self.export)] {
            if let Some(topic) = list
                .iter()
                .find(|t| list.iter().filter(|u| u == t).count() > 1)
            {
                return Err(Invalid::new(key, format!("{topic:?}"), "is named twice"));
            }
        }
        if let Some(topic) = self.import.iter().find(|t| self.export.contains(t)) {
            return Err(Invalid::new(
                "import",
                format!("{topic:?}"),
                "is exported too: a service crosses one way",
            ));
        }
        let talks_out = !self.import.is_empty() || !self.forward.is_empty();
        if talks_out && self.remote == self.stack {
            return Err(Invalid::new(
                "remote",
                format!("{:?}", self.remote),
                "must differ from stack: a bridge imports and forwards from another stack",
            ));
        }
        if let Some(command) = self.forward.iter().find(|c| self.accept.contains(c)) {
            return Err(Invalid::new(
                "forward",
                format!("{command:?}"),
                "is accepted too: a command crosses one way",
            ));
        }
        Ok(())
    }
}

pub use check::LoadError;

impl BridgeConfig {
    /// `text` laid over the defaults, checked.
    pub fn from_toml(text: &str) -> Result<Self, check::ConfigError> {
        check::from_toml_over(text, &Self::default())
    }

    /// Reads, parses and checks `path`; the certificate paths are then relative to the
    /// file's folder.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let mut config = check::config_file(path, rally_program::read_text(path), Self::from_toml)?;
        let folder = path.parent().unwrap_or(Path::new(""));
        if let Some(door) = config.authenticated.as_mut() {
            for file in [&mut door.ca, &mut door.certificate, &mut door.key] {
                check::relative_to(folder, file);
            }
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_defaults_export_and_take_no_command() {
        let config = BridgeConfig::from_toml("").unwrap();
        assert!(config.accept.is_empty() && config.forward.is_empty());
        assert_eq!(config.open.listen, ["tcp/127.0.0.1:7447"]);
        let shipped = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/bridge.toml"),
        )
        .unwrap();
        assert_eq!(BridgeConfig::from_toml(&shipped).unwrap(), config);
    }

    #[test]
    fn commands_need_the_authenticated_door_and_names_are_checked() {
        let error = BridgeConfig::from_toml("accept = [\"policy\"]").unwrap_err();
        assert!(error.to_string().contains("[authenticated]"), "{error}");
        let error = BridgeConfig::from_toml("stack = \"a/b\"").unwrap_err();
        assert!(error.to_string().starts_with("stack = \"a/b\""), "{error}");
        let error = BridgeConfig::from_toml("[open]\nlisten = [\"udp/1.2.3.4:5\"]").unwrap_err();
        assert!(error.to_string().starts_with("open.listen[0]"), "{error}");
        let door = "[authenticated]\nca = \"ca.pem\"\ncertificate = \"a.pem\"\nkey = \"a.key\"\n";
        let error =
            BridgeConfig::from_toml(&format!("import = [\"episodes\"]\n{door}")).unwrap_err();
        assert!(error.to_string().contains("crosses one way"), "{error}");
        // Nothing comes in at the open door: observations (which move the arm) least of
        // all.
        for keys in [
            "export = []\nimport = [\"observations\"]",
            "export = []\nimport = [\"telemetry\"]",
            "forward = [\"policy\"]",
        ] {
            let error = BridgeConfig::from_toml(keys).unwrap_err().to_string();
            assert!(
                error.contains("[authenticated]") && error.contains("read-only"),
                "{keys}: {error}"
            );
        }
        let error = BridgeConfig::from_toml("export = [\"pose\"]").unwrap_err();
        assert!(error.to_string().contains("pose"), "{error}");
    }
}
