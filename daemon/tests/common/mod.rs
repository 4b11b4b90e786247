//! What rallyd's multi-process tests share: a test's own iceoryx2 domain, the processes
//! it starts (stopped however the test ends), and launching a ball.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rally_core::ipc::messages::{EpisodeReport, LaunchRequest, LaunchResponse};
use rally_core::ipc::{PREFIX_VARIABLE, open_node_with_prefix, pub_sub, remove_domain, services};

/// Held by the tests that time things on the wall clock, so that they do not share the
/// two cores with each other's processes.
pub static TIMING: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The timing lock, whether or not an earlier holder panicked.
pub fn timing() -> std::sync::MutexGuard<'static, ()> {
    TIMING
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A test's iceoryx2 domain; its last file is removed when the test ends.
pub struct Domain(pub String);

impl Domain {
    pub fn new(test: &str) -> Self {
        Self(format!("rally_d_{}_{test}_", std::process::id()))
    }

    pub fn node(&self) -> Node<ipc::Service> {
        open_node_with_prefix("test", Some(&self.0)).expect("a node")
    }

    /// `program` (a binary of the workspace) in this domain, from the repository root.
    pub fn command(&self, program: &Path, args: &[&str]) -> Command {
        assert!(
            program.exists(),
            "{} is missing: build the workspace",
            program.display()
        );
        let mut command = Command::new(program);
        command
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .args(args)
            .env(PREFIX_VARIABLE, &self.0);
        command
    }

    /// [`Self::command`] started, its output discarded.
    pub fn start(&self, program: &Path, args: &[&str]) -> Process {
        Process(
            self.command(program, args)
                .stderr(Stdio::null())
                .stdout(Stdio::null())
                .spawn()
                .expect("the process starts"),
        )
    }

    pub fn rallyd(&self) -> Process {
        self.start(Path::new(env!("CARGO_BIN_EXE_rallyd")), &["--lockstep"])
    }

    pub fn sim(&self) -> Process {
        self.start(&sibling("rally-sim"), &["--lockstep"])
    }

    pub fn tracker(&self) -> Process {
        self.start(
            &sibling("rally"),
            &["tracker", "--source", "sim", "--dropout", "0"],
        )
    }

    /// The sim, rallyd and the tracker, given half a second to open their ports.
    pub fn stack(&self) -> Stack {
        let stack = Stack {
            sim: self.sim(),
            rallyd: self.rallyd(),
            tracker: self.tracker(),
        };
        std::thread::sleep(Duration::from_millis(500));
        stack
    }
}

/// The three processes of a simulated stack; each stops when dropped, in the reverse of
/// the order they started (fields drop in declaration order).
pub struct Stack {
    pub tracker: Process,
    pub rallyd: Process,
    pub sim: Process,
}

impl Drop for Domain {
    fn drop(&mut self) {
        // A node opened now removes what killed processes left; then the domain's file.
        drop(open_node_with_prefix("cleanup", Some(&self.0)));
        let _ = remove_domain(&self.0);
    }
}

pub struct Process(pub Child);

impl Process {
    pub fn signal(&mut self, signal: &str) {
        let _ = Command::new("kill")
            .args([signal, &self.0.id().to_string()])
            .status();
    }

    /// SIGTERM, and how it ended and how long that took.
    pub fn terminate(&mut self) -> (ExitStatus, Duration) {
        let start = Instant::now();
        self.signal("-TERM");
        let status = self.0.wait().expect("the process ends");
        (status, start.elapsed())
    }
}

impl Drop for Process {
    /// SIGTERM for a clean exit (its shared memory released), SIGKILL after 2 s.
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            self.signal("-TERM");
            let gone = within(Duration::from_secs(2), || self.0.try_wait().ok().flatten());
            if gone.is_none() {
                let _ = self.0.kill();
            }
        }
        let _ = self.0.wait();
    }
}

/// A binary built beside rallyd.
pub fn sibling(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_rallyd")).with_file_name(name)
}

/// A subscriber to `service` in the node's domain, with `history` samples of the past.
pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
    history: usize,
) -> Subscriber<ipc::Service, T, ()> {
    pub_sub::<T>(node, service, history)
        .expect("the service")
        .subscriber_builder()
        .create()
        .expect("a subscriber")
}

/// Polls `f` every 200 µs for up to `within`.
pub fn within<T>(within: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < within {
        if let Some(value) = f() {
            return Some(value);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    None
}

/// The next episode report rallyd publishes, if one comes within `within`.
pub fn next_episode(
    episodes: &Subscriber<ipc::Service, EpisodeReport, ()>,
    within_: Duration,
) -> Option<EpisodeReport> {
    within(within_, || episodes.receive().unwrap().map(|r| *r))
}

/// Throws a ball at (y, z) on the hitting plane through the sim's launch service.
pub fn launch(node: &Node<ipc::Service>, target: [f64; 2], seed: u64) -> LaunchResponse {
    let name: ServiceName = services::LAUNCH.try_into().expect("a service name");
    let client = node
        .service_builder(&name)
        .request_response::<LaunchRequest, LaunchResponse>()
        .max_clients(16)
        .open_or_create()
        .expect("the launch service")
        .client_builder()
        .create()
        .expect("a client");
    let pending = client
        .send_copy(LaunchRequest {
            speed: 0.0,
            target,
            has_target: 1,
            has_seed: 1,
            seed,
        })
        .expect("sent");
    within(Duration::from_secs(5), || {
        pending.receive().expect("an answer").map(|r| *r)
    })
    .expect("the sim answers the launch")
}
