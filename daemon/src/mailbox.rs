//! The loop's mailboxes to the request thread: wait-free single-producer single-consumer
//! rings (rtrb), allocated at start. Accepted policies and targets go in; replaced
//! policies come back out to be dropped there, so the loop thread never frees one.

use rally_core::policy::GaussianPolicy;

/// The request thread's ends.
pub struct RequestSide {
    pub policies: rtrb::Producer<(u64, GaussianPolicy)>,
    pub targets: rtrb::Producer<[f64; 2]>,
    pub retired: rtrb::Consumer<GaussianPolicy>,
}

/// The loop's ends.
pub struct LoopSide {
    pub policies: rtrb::Consumer<(u64, GaussianPolicy)>,
    pub targets: rtrb::Consumer<[f64; 2]>,
    pub retired: rtrb::Producer<GaussianPolicy>,
}

/// Both ends of every mailbox.
pub fn mailboxes() -> (RequestSide, LoopSide) {
    let (policies_in, policies_out) = rtrb::RingBuffer::new(2);
    let (targets_in, targets_out) = rtrb::RingBuffer::new(8);
    let (retired_in, retired_out) = rtrb::RingBuffer::new(4);
    (
        RequestSide {
            policies: policies_in,
            targets: targets_in,
            retired: retired_out,
        },
        LoopSide {
            policies: policies_out,
            targets: targets_out,
            retired: retired_in,
        },
    )
}
