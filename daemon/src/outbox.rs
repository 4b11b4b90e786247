//! What the loop publishes besides its commands — telemetry and episode reports — and
//! its fault log, sent by a thread of their own. The loop hands each over through a
//! wait-free ring and wakes the thread (one futex call, nothing allocated); the thread
//! sends them, sets up the connections of subscribers that joined since (iceoryx2 maps
//! a new subscriber's buffer and names it: allocations and system calls) and writes
//! the log. A `rally status` polled every second or a learner that subscribes costs
//! the loop nothing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use rally_ipc::iceoryx2::port::update_connections::UpdateConnections;
use rally_ipc::messages::{EpisodeReport, Telemetry};
use rally_ipc::{IpcError, services};
use rtrb::{Consumer, Producer, RingBuffer};

use crate::faults::{FaultChange, describe};

/// Telemetry, reports and fault changes the rings hold: seconds of each at their rates,
/// so only a thread starved for that long loses any (counted).
const TELEMETRY_RING: usize = 64;
const EPISODE_RING: usize = 64;
const FAULT_RING: usize = 64;

/// How long the thread sleeps when not woken: it also sets up new connections then.
const IDLE: Duration = Duration::from_millis(20);

/// The loop's end of the outbox.
pub struct Outbox {
    telemetry: Producer<Telemetry>,
    episodes: Producer<EpisodeReport>,
    faults: Producer<FaultChange>,
    thread: Thread,
    /// Sends that failed on the thread, taken by the loop as IPC errors.
    errors: Arc<AtomicU64>,
    /// Set when the daemon is done: the thread sends what is left and ends.
    closed: Arc<AtomicBool>,
    /// Items the rings had no room for.
    pub dropped: u64,
}

impl Outbox {
    /// Hands telemetry to the thread.
    pub fn telemetry(&mut self, telemetry: Telemetry) {
        self.dropped += u64::from(self.telemetry.push(telemetry).is_err());
    }

    /// Hands an episode report to the thread.
    pub fn episode(&mut self, report: EpisodeReport) {
        self.dropped += u64::from(self.episodes.push(report).is_err());
    }

    /// Hands a fault change to the log.
    pub fn fault(&mut self, change: FaultChange) {
        self.dropped += u64::from(self.faults.push(change).is_err());
    }

    /// Wakes the thread to send what was handed over.
    pub fn wake(&self) {
        self.thread.unpark();
    }

    /// Sends that failed on the thread since the last call.
    pub fn take_errors(&self) -> u32 {
        self.errors
            .swap(0, Ordering::Relaxed)
            .min(u64::from(u32::MAX)) as u32
    }

    /// The daemon is done: the thread sends what is left and ends.
    pub fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        self.thread.unpark();
    }
}

/// The thread's end.
struct Sender {
    telemetry: Consumer<Telemetry>,
    episodes: Consumer<EpisodeReport>,
    faults: Consumer<FaultChange>,
    errors: Arc<AtomicU64>,
}

/// Starts the thread in `prefix`'s domain (its node and ports are made on it: iceoryx2's
/// ports stay on their thread); it ends once [`Outbox::close`]d and everything handed
/// over has been sent.
pub fn start(prefix: Option<&str>) -> Result<(Outbox, JoinHandle<()>), IpcError> {
    let (telemetry, telemetry_out) = RingBuffer::new(TELEMETRY_RING);
    let (episodes, episodes_out) = RingBuffer::new(EPISODE_RING);
    let (faults, faults_out) = RingBuffer::new(FAULT_RING);
    let errors = Arc::new(AtomicU64::new(0));
    let closed = Arc::new(AtomicBool::new(false));
    let stop = closed.clone();
    let mut sender = Sender {
        telemetry: telemetry_out,
        episodes: episodes_out,
        faults: faults_out,
        errors: errors.clone(),
    };
    let handle = crate::worker::start(
        "outbox",
        "rallyd-outbox",
        prefix,
        |node| {
            let telemetry = services::TELEMETRY.publisher(node)?;
            let episodes = services::EPISODES.publisher(node)?;
            Ok((telemetry, episodes))
        },
        move |(telemetry, episodes)| loop {
            let stopping = stop.load(Ordering::SeqCst);
            sender.send(&telemetry, &episodes);
            if stopping {
                return;
            }
            let _ = telemetry.update_connections();
            let _ = episodes.update_connections();
            std::thread::park_timeout(IDLE);
        },
    )?;
    let outbox = Outbox {
        telemetry,
        episodes,
        faults,
        thread: handle.thread().clone(),
        errors,
        closed,
        dropped: 0,
    };
    Ok((outbox, handle))
}

impl Sender {
    /// Sends everything handed over, and logs the fault changes.
    fn send(
        &mut self,
        telemetry: &rally_ipc::Publisher<Telemetry>,
        episodes: &rally_ipc::Publisher<EpisodeReport>,
    ) {
        let mut failed = 0;
        while let Ok(report) = self.episodes.pop() {
            failed += u64::from(episodes.send_copy(report).is_err());
        }
        while let Ok(sample) = self.telemetry.pop() {
            failed += u64::from(telemetry.send_copy(sample).is_err());
        }
        while let Ok(change) = self.faults.pop() {
            crate::note!("rallyd: {}", describe(&change));
        }
        if failed > 0 {
            self.errors.fetch_add(failed, Ordering::Relaxed);
        }
    }
}
