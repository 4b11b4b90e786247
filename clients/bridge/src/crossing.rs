//! The four ways a service crosses: a topic exported (iceoryx2 → Zenoh) or imported
//! (Zenoh → iceoryx2); a command accepted (a Zenoh query answered by this domain's
//! rallyd) or forwarded (this domain's request answered by another stack's bridge); and
//! the refusal of a command that may not cross. Each is polled by the bridge's loop and
//! never waits: requests in flight are kept with their deadline.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rally_ipc::iceoryx2::active_request::ActiveRequest;
use rally_ipc::iceoryx2::pending_response::PendingResponse;
use rally_ipc::iceoryx2::prelude::ipc;
use rally_ipc::{Client, Publisher, Server, Subscriber};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable, Reply};
use zenoh::sample::Sample;

use crate::answer::{Answer, Answers, Retag, Running};
use crate::codec::{decode, encode};
use crate::log::Counts;
use crate::versions::{Versions, stack_of};

/// A message that crosses: an iceoryx2 payload that serde encodes.
pub use rally_ipc::messages::Message;

/// What every crossing's pump sees of the bridge.
pub struct Context<'a> {
    pub now: Instant,
    pub running: &'a Running,
    pub counts: &'a mut Counts,
    pub versions: &'a mut Versions,
}

/// One crossing, polled.
pub trait Crossing {
    /// Moves what is waiting; true when something moved.
    fn pump(&mut self, cx: &mut Context) -> bool;
}

/// This domain's samples of a topic, published through every door.
pub struct Export<T: Message> {
    pub subscriber: Subscriber<T>,
    pub publishers: Vec<zenoh::pubsub::Publisher<'static>>,
}

impl<T: Message> Crossing for Export<T> {
    fn pump(&mut self, cx: &mut Context) -> bool {
        let counts = &mut *cx.counts;
        let mut moved = false;
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => break,
                Err(_) => {
                    counts.ipc_errors += 1;
                    break;
                }
            };
            let bytes = encode(&*sample);
            for publisher in &self.publishers {
                if publisher.put(bytes.clone()).wait().is_err() {
                    counts.network_errors += 1;
                }
            }
            counts.status.exported += 1;
            moved = true;
        }
        moved
    }
}

/// Another stack's samples of a topic, published in this domain.
pub struct Import<T: Message> {
    pub subscriber: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    pub publisher: Publisher<T>,
    pub what: &'static str,
}

impl<T: Message + Retag> Crossing for Import<T> {
    fn pump(&mut self, cx: &mut Context) -> bool {
        let counts = &mut *cx.counts;
        let mut moved = false;
        while let Ok(Some(sample)) = self.subscriber.try_recv() {
            moved = true;
            match decode::<T>(&sample.payload().to_bytes(), self.what) {
                Ok(mut message) => {
                    message.retag(stack_of(sample.key_expr().as_str()), cx.versions);
                    if self.publisher.send_copy(message).is_err() {
                        counts.ipc_errors += 1;
                    }
                    counts.status.imported += 1;
                }
                Err(error) => counts.malformed(&error, sample.key_expr().as_str()),
            }
        }
        moved
    }
}

/// Queries for a command answered by this domain's rallyd: decoded, sent to its server,
/// its answer sent back as it is. They go to rallyd [`IN_FLIGHT`] at a time and wait
/// their turn in arrival order meanwhile, each peer (named by the Zenoh id its query
/// carries as attachment, as rally's clients and bridges attach) with at most
/// [`WAITING_PER_PEER`] waiting: a peer that floods the door is told it is busy, and
/// every other peer's command still goes through.
pub struct Accept<Req: Message, Res: Message> {
    pub queryable: Queryable<FifoChannelHandler<Query>>,
    /// Its own key: the reply's, so that an asker of every stack knows whose it is.
    pub key: String,
    pub client: Client<Req, Res>,
    pub timeout: Duration,
    pub what: &'static str,
    pub waiting: VecDeque<Waiting<Req>>,
    #[allow(clippy::type_complexity)]
    pub pending: Vec<(
        Query,
        PendingResponse<ipc::Service, Req, (), Res, ()>,
        Instant,
    )>,
}

/// A command waiting for rallyd: who asked, the query to answer, the request, and until
/// when it may wait.
pub struct Waiting<Req> {
    peer: String,
    query: Query,
    request: Req,
    deadline: Instant,
}

/// Commands at rallyd's server at once: it answers each within a poll of its request
/// thread, so more would only wait there.
pub const IN_FLIGHT: usize = 2;
/// Commands one peer may have waiting; beyond, it is told the bridge is busy.
pub const WAITING_PER_PEER: usize = 4;
/// Commands all peers may have waiting (each holds its payload: a policy is ~220 KB).
pub const WAITING: usize = 64;

/// The peer a query names in its attachment (its Zenoh id), or "anonymous".
pub fn peer_of(query: &Query) -> String {
    query
        .attachment()
        .and_then(|a| a.try_to_string().ok().map(|s| s.into_owned()))
        .filter(|s| !s.is_empty() && s.len() <= 64)
        .unwrap_or_else(|| "anonymous".into())
}

impl<Req: Message, Res: Message + Answer> Accept<Req, Res> {
    /// Takes the door's new queries into the queue, or refuses them (malformed, or the
    /// peer or the bridge too busy).
    fn admit(&mut self, cx: &mut Context) -> bool {
        let mut moved = false;
        while let Ok(Some(query)) = self.queryable.try_recv() {
            moved = true;
            let bytes = query.payload().map(|p| p.to_bytes().into_owned());
            let request = match bytes.as_deref().map(|b| decode::<Req>(b, self.what)) {
                Some(Ok(request)) => request,
                Some(Err(error)) => {
                    cx.counts.malformed(&error, query.key_expr().as_str());
                    let _ = query.reply_err(error.to_string()).wait();
                    continue;
                }
                None => {
                    let reason = format!("a {} query without a payload", self.what);
                    self.refuse(&query, &reason, cx);
                    continue;
                }
            };
            let peer = peer_of(&query);
            let of_peer = self.waiting.iter().filter(|w| w.peer == peer).count();
            if of_peer >= WAITING_PER_PEER || self.waiting.len() >= WAITING {
                let reason = format!(
                    "the bridge is busy: {of_peer} of this peer's and {} commands in all wait \
                     for rallyd; ask again when one is answered",
                    self.waiting.len()
                );
                self.refuse(&query, &reason, cx);
                continue;
            }
            self.waiting.push_back(Waiting {
                peer,
                query,
                request,
                deadline: cx.now + self.timeout,
            });
        }
        moved
    }

    fn refuse(&self, query: &Query, reason: &str, cx: &mut Context) {
        cx.counts.refuse(self.what, "authenticated", reason);
        let answer = Res::refused(reason, cx.running);
        let _ = query.reply(&self.key, encode(&answer)).wait();
    }

    /// Hands waiting commands to rallyd while it has room, oldest first.
    fn dispatch(&mut self, cx: &mut Context) -> bool {
        let mut moved = false;
        while self.pending.len() < IN_FLIGHT {
            let Some(next) = self.waiting.pop_front() else {
                break;
            };
            moved = true;
            if cx.now >= next.deadline {
                let reason = format!("rallyd did not answer the {} in time", self.what);
                let _ = next.query.reply_err(reason).wait();
                cx.counts.status.unanswered += 1;
                continue;
            }
            match self.client.send_copy(next.request) {
                Ok(pending) => self.pending.push((next.query, pending, next.deadline)),
                Err(_) => {
                    cx.counts.ipc_errors += 1;
                    let _ = next
                        .query
                        .reply_err("the bridge could not reach rallyd")
                        .wait();
                }
            }
        }
        moved
    }
}

impl<Req: Message, Res: Message + Answer> Crossing for Accept<Req, Res> {
    fn pump(&mut self, cx: &mut Context) -> bool {
        let mut moved = self.admit(cx);
        moved |= self.dispatch(cx);
        let (now, counts) = (cx.now, &mut *cx.counts);
        let mut i = 0;
        while i < self.pending.len() {
            let (query, pending, deadline) = &self.pending[i];
            match pending.receive() {
                Ok(Some(answer)) => {
                    let _ = query.reply(&self.key, encode(&*answer)).wait();
                    counts.status.answered += 1;
                }
                Ok(None) if now < *deadline => {
                    i += 1;
                    continue;
                }
                Ok(None) | Err(_) => {
                    let reason = format!("rallyd did not answer the {} in time", self.what);
                    let _ = query.reply_err(reason).wait();
                    counts.status.unanswered += 1;
                }
            }
            self.pending.swap_remove(i);
            moved = true;
        }
        moved | self.dispatch(cx)
    }
}

/// Queries for a command that may not cross this door: refused with the reason, logged,
/// counted.
pub struct Refuse<Res: Message> {
    pub queryable: Queryable<FifoChannelHandler<Query>>,
    pub key: String,
    pub door: &'static str,
    pub what: &'static str,
    pub reason: &'static str,
    pub answer: core::marker::PhantomData<fn() -> Res>,
}

impl<Res: Message + Answer> Crossing for Refuse<Res> {
    fn pump(&mut self, cx: &mut Context) -> bool {
        let mut moved = false;
        while let Ok(Some(query)) = self.queryable.try_recv() {
            moved = true;
            cx.counts.refuse(self.what, self.door, self.reason);
            let answer = Res::refused(self.reason, cx.running);
            let _ = query.reply(&self.key, encode(&answer)).wait();
        }
        moved
    }
}

/// A request asked of the network, and the answers so far.
pub struct InFlight<Req: Message, Res: Message> {
    request: ActiveRequest<ipc::Service, Req, (), Res, ()>,
    replies: FifoChannelHandler<Reply>,
    answers: Answers<Res>,
    deadline: Instant,
}

/// This domain's requests for a command, served here and asked of the other stack — or
/// of every stack (`remote = "*"`), whose answers are gathered into one: taken if every
/// stack took it.
pub struct Forward<Req: Message, Res: Message> {
    pub server: Server<Req, Res>,
    pub session: zenoh::Session,
    pub key: String,
    pub timeout: Duration,
    pub what: &'static str,
    pub pending: Vec<InFlight<Req, Res>>,
}

impl<Req: Message, Res: Message> InFlight<Req, Res> {
    /// The replies that came to the query for a `what` at `key`; true once it is over
    /// (every stack answered, or the deadline passed).
    fn gather(&mut self, what: &'static str, key: &str, now: Instant, counts: &mut Counts) -> bool {
        loop {
            match self.replies.try_recv() {
                Ok(Some(reply)) => {
                    let answer = match reply.result() {
                        Ok(sample) => {
                            let stack = stack_of(sample.key_expr().as_str()).to_owned();
                            match decode::<Res>(&sample.payload().to_bytes(), what) {
                                Ok(answer) => (stack, Ok(answer)),
                                Err(error) => {
                                    counts.malformed(&error, key);
                                    (stack, Err(error.to_string()))
                                }
                            }
                        }
                        Err(error) => {
                            let text = error.payload().try_to_string().map(|s| s.into_owned());
                            (
                                "?".to_owned(),
                                Err(text.unwrap_or_else(|_| "refused".into())),
                            )
                        }
                    };
                    self.answers.push(answer);
                }
                Ok(None) => return now >= self.deadline,
                // The query is over: every stack it reached has answered.
                Err(_) => return true,
            }
        }
    }
}

impl<Req: Message, Res: Message + Answer> Crossing for Forward<Req, Res> {
    fn pump(&mut self, cx: &mut Context) -> bool {
        let mut moved = false;
        loop {
            let request = match self.server.receive() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(_) => {
                    cx.counts.ipc_errors += 1;
                    break;
                }
            };
            moved = true;
            let asked = self
                .session
                .get(&self.key)
                .payload(encode(&*request))
                .attachment(self.session.zid().to_string())
                .allowed_destination(zenoh::sample::Locality::Remote)
                .timeout(self.timeout)
                .wait();
            match asked {
                Ok(replies) => self.pending.push(InFlight {
                    request,
                    replies,
                    answers: Vec::new(),
                    deadline: cx.now + self.timeout,
                }),
                Err(e) => {
                    cx.counts.network_errors += 1;
                    let reason = format!("asking {}: {e}", self.key);
                    let _ = request.send_copy(Res::refused(&reason, cx.running));
                }
            }
        }
        let mut i = 0;
        while i < self.pending.len() {
            if !self.pending[i].gather(self.what, &self.key, cx.now, cx.counts) {
                i += 1;
                continue;
            }
            let mut call = self.pending.swap_remove(i);
            if call.answers.is_empty() {
                cx.counts.status.unanswered += 1;
            } else {
                cx.counts.status.answered += 1;
            }
            let answers = std::mem::take(&mut call.answers);
            let answer = Res::gather(answers, cx.versions, cx.running);
            if call.request.send_copy(answer).is_err() {
                cx.counts.ipc_errors += 1;
            }
            moved = true;
        }
        moved
    }
}
