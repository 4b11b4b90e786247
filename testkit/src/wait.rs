//! Waiting on the wall clock.

use std::time::{Duration, Instant};

use rally_ipc::Subscriber;
use rally_ipc::iceoryx2::prelude::ZeroCopySend;

/// Polls `f` every 200 µs until it yields or `within` passes.
pub fn within<T>(within: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    loop {
        if let Some(value) = f() {
            return Some(value);
        }
        if start.elapsed() >= within {
            return None;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// The next sample on `subscriber`, if one comes within `within`.
pub fn next<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    subscriber: &Subscriber<T>,
    within_: Duration,
) -> Option<T> {
    within(within_, || subscriber.receive().ok().flatten().map(|s| *s))
}
