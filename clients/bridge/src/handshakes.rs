//! TLS handshakes the authenticated door refused: a peer with no certificate, one the
//! lab's CA did not sign, or none in time.
//!
//! Zenoh's TLS listener drops such a peer inside its accept loop and says so only in a
//! warning (`zenoh_link_tls`: the rustls error, then "Hint: increase the system open file
//! limit."); it has no callback. [`RefusedHandshakes`] is a tracing layer that counts those
//! warnings, so that the bridge's status can show them; written here because nothing
//! else sees them. The test of two domains guards the line's wording.

use std::sync::atomic::{AtomicU64, Ordering};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::{EnvFilter, Targets};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// Handshakes refused in this process so far (the tracing subscriber is one per process,
/// and so is this count).
static REFUSED: AtomicU64 = AtomicU64::new(0);

/// The handshakes the authenticated door refused so far.
pub fn refused() -> u64 {
    REFUSED.load(Ordering::Relaxed)
}

/// Zenoh's TLS listener's line for a connection it failed to accept.
const ACCEPT_FAILED: &str = "Hint: increase the system open file limit";

/// Counts the TLS listener's failed accepts.
pub struct RefusedHandshakes;

impl RefusedHandshakes {
    /// The events it looks at: the TLS link's warnings, nothing else.
    pub fn targets() -> Targets {
        Targets::new().with_target("zenoh_link_tls", Level::WARN)
    }
}

impl<S: Subscriber> Layer<S> for RefusedHandshakes {
    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut message = FindsText { found: false };
        event.record(&mut message);
        if message.found {
            REFUSED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Whether an event's message holds [`ACCEPT_FAILED`].
struct FindsText {
    found: bool,
}

impl Visit for FindsText {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.found |= format!("{value:?}").contains(ACCEPT_FAILED);
        }
    }
}

/// The process's log: Zenoh's lines through `RUST_LOG` (`fallback` without it), and the
/// refused handshakes counted.
pub fn init_log(fallback: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(fallback));
    let lines = tracing_subscriber::fmt::layer().with_target(true);
    // Another subscriber already set (a test's) keeps its place.
    let _ = tracing_subscriber::registry()
        .with(lines.with_filter(filter))
        .with(RefusedHandshakes.with_filter(RefusedHandshakes::targets()))
        .try_init();
}
