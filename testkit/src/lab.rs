//! Bridges between a test's domains: a lab's certificates made by the shipped script,
//! loopback ports, and bridge configs written from their keys.

use std::fmt::Write as _;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;

use std::time::Duration;

use rally_ipc::services;

use crate::domain::{Domain, Process, workspace_root};
use crate::wait::next;

/// A port nothing listens at now.
pub fn free_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("a loopback port");
    listener.local_addr().expect("its address").port()
}

/// A CA in `dir` and a certificate for each of `names`, by deploy/bridge/make-lab-ca.sh.
pub fn lab_ca(dir: &Path, names: &[&str]) {
    let script = workspace_root().join("deploy/bridge/make-lab-ca.sh");
    let output = Command::new("bash")
        .arg(script)
        .arg(dir)
        .args(names)
        .output()
        .expect("bash runs the script");
    crate::domain::success("make-lab-ca.sh", &output);
}

/// One bridge's config, key by key.
#[derive(Clone, Debug, Default)]
pub struct BridgeKeys<'a> {
    pub stack: &'a str,
    pub remote: &'a str,
    pub export: &'a [&'a str],
    pub import: &'a [&'a str],
    pub accept: &'a [&'a str],
    pub forward: &'a [&'a str],
    pub open_listen: Vec<String>,
    pub open_connect: Vec<String>,
    /// The authenticated door: the CA's folder and this bridge's certificate's name.
    pub identity: Option<(PathBuf, &'a str)>,
    pub tls_listen: Vec<String>,
    pub tls_connect: Vec<String>,
}

impl<'a> BridgeKeys<'a> {
    /// A learner's bridge to every stack (`remote = "*"`) at the authenticated doors on
    /// `ports`: their episodes in, its policy pushes out, with certificate `learner` of
    /// the CA in `lab`.
    pub fn learner_of_every_stack(lab: &Path, ports: &[u16]) -> Self {
        Self {
            stack: "learner",
            remote: "*",
            import: &["episodes"],
            forward: &["policy"],
            identity: Some((lab.to_path_buf(), "learner")),
            tls_connect: ports.iter().map(|p| format!("tls/localhost:{p}")).collect(),
            ..Self::default()
        }
    }

    pub fn toml(&self) -> String {
        let mut text = format!(
            "stack = {:?}\nremote = {:?}\nexport = {:?}\nimport = {:?}\naccept = {:?}\n\
             forward = {:?}\n[open]\nlisten = {:?}\nconnect = {:?}\n",
            self.stack,
            if self.remote.is_empty() {
                "wam"
            } else {
                self.remote
            },
            self.export,
            self.import,
            self.accept,
            self.forward,
            self.open_listen,
            self.open_connect
        );
        if let Some((folder, name)) = &self.identity {
            let _ = write!(
                text,
                "[authenticated]\nlisten = {:?}\nconnect = {:?}\nca = {:?}\ncertificate = {:?}\nkey = {:?}\n",
                self.tls_listen,
                self.tls_connect,
                folder.join("ca.pem").display(),
                folder.join(format!("{name}.pem")).display(),
                folder.join(format!("{name}.key")).display()
            );
        }
        text
    }
}

impl Domain {
    /// rally-bridge in this domain with `keys`, its config written into `dir`, once it
    /// has opened every service (its first status is out): a request sent before its
    /// server is up would be lost.
    pub fn bridge(&self, dir: &Path, keys: &BridgeKeys) -> Process {
        let path = dir.join(format!("{}{}-bridge.toml", self.prefix, keys.stack));
        std::fs::write(&path, keys.toml()).expect("the bridge's config is written");
        let status = services::BRIDGE_STATUS
            .subscriber(&self.node())
            .expect("a subscriber to the bridge's status");
        let bridge = self.start("rally-bridge", &["--config", &path.to_string_lossy()]);
        next(&status, Duration::from_secs(20)).expect("the bridge comes up");
        bridge
    }
}

/// Throws a ball in `prefix`'s domain, waits for its report and for the arm to be back at
/// rest (a ball thrown during the retract is not played), again, until `stop`; the policy
/// versions of the committed reports.
pub fn thrower(
    prefix: String,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    first_seed: u64,
) -> std::thread::JoinHandle<Vec<u64>> {
    use rally_ipc::messages::Phase;
    use std::sync::atomic::Ordering;
    std::thread::spawn(move || {
        let node = rally_ipc::open_node_with_prefix("thrower", Some(&prefix)).expect("a node");
        let episodes = services::EPISODES.subscriber(&node).expect("episodes");
        let telemetry = services::TELEMETRY.subscriber(&node).expect("telemetry");
        while episodes.receive().ok().flatten().is_some() {}
        let mut versions = Vec::new();
        for seed in first_seed.. {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            // Over the middle of the hitting area.
            let target = [
                0.3 * ((seed % 5) as f64 - 2.0) / 2.0,
                1.0 + 0.05 * (seed % 4) as f64,
            ];
            crate::launch(&node, target, seed);
            if let Some(report) = next(&episodes, Duration::from_secs(10)) {
                if report.is_committed() {
                    versions.push(report.policy_version);
                }
                while telemetry.receive().ok().flatten().is_some() {}
                crate::within(Duration::from_secs(10), || {
                    next(&telemetry, Duration::from_millis(100))
                        .filter(|t| t.phase() == Some(Phase::Idle))
                });
            }
        }
        versions
    })
}

/// A simulated stack in lockstep (rally-sim, the sim's tracker, rallyd with
/// `rallyd_keys`) in a domain of its own, behind a bridge for stack `name` that exports
/// its episodes and takes policy pushes at an authenticated door on `port`, with the
/// certificate `name` of the CA in `lab`.
pub struct BridgedStack {
    // Before the domain: the processes stop first.
    _processes: [Process; 4],
    pub domain: Domain,
}

impl BridgedStack {
    pub fn start(dir: &Path, lab: &Path, name: &str, port: u16, rallyd_keys: &str) -> Self {
        let domain = Domain::new(name);
        let config = domain.rallyd_config(rallyd_keys);
        let sim = domain.sim();
        let tracker = domain.tracker();
        let rallyd = domain.start("rallyd", &["--lockstep", "--config", &config]);
        let bridge = domain.bridge(
            dir,
            &BridgeKeys {
                stack: name,
                export: &["episodes"],
                accept: &["policy"],
                identity: Some((lab.to_path_buf(), name)),
                tls_listen: vec![format!("tls/127.0.0.1:{port}")],
                ..BridgeKeys::default()
            },
        );
        Self {
            _processes: [bridge, rallyd, tracker, sim],
            domain,
        }
    }

    /// Waits until `peers` peers are connected at the bridge's authenticated door.
    pub fn await_peers(&self, peers: u32) {
        let status = services::BRIDGE_STATUS
            .subscriber(&self.domain.node())
            .expect("the bridge's status");
        crate::within(Duration::from_secs(20), || {
            let s = next(&status, Duration::from_millis(600))?;
            (s.authenticated_peers >= peers).then_some(())
        })
        .expect("the peers connect to the stack's bridge");
    }
}
