//! The IPC comparison: one 200-byte message ping-ponged between two processes, over
//! iceoryx2 (shared memory, zero-copy; both sides poll `receive()` in a busy loop, as a
//! real-time loop polls), a Unix domain socket and a pipe (blocking reads: the kernel wakes
//! the reader), one after the other in the same run. One-way latency = round trip / 2.
//! `target/release/ipc [--round-trips 100000] [--json]`

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use hdrhistogram::Histogram;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use rally_benches::latencies::{Latencies, histogram};
use rally_benches::steal::CpuTimes;
use rally_ipc::{PREFIX_VARIABLE, PubSub, open_node, open_node_with_prefix};
use rally_testkit::Domain;
use serde::Serialize;

const SIZE: usize = 200;
/// The benchmark's own two services: one publisher and one subscriber each.
const PING: PubSub<Message> = PubSub::new("rally/bench/ping", 0, 64, 1, 1);
const PONG: PubSub<Message> = PubSub::new("rally/bench/pong", 0, 64, 1, 1);
/// Round trips before the measured ones: caches, page faults, connections.
const WARM_UP: u64 = 2000;
/// The sequence that ends a pong process.
const STOP: u64 = u64::MAX;

/// The message: a sequence number and payload, 200 bytes in all.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
struct Message {
    sequence: u64,
    payload: [u8; SIZE - 8],
}

const _: () = assert!(size_of::<Message>() == SIZE);

impl Message {
    fn new(sequence: u64) -> Self {
        Self {
            sequence,
            payload: [0x5a; SIZE - 8],
        }
    }

    fn to_bytes(self) -> [u8; SIZE] {
        let mut bytes = [0x5a; SIZE];
        bytes[..8].copy_from_slice(&self.sequence.to_le_bytes());
        bytes
    }

    fn sequence_of(bytes: &[u8; SIZE]) -> u64 {
        let mut head = [0; 8];
        head.copy_from_slice(&bytes[..8]);
        u64::from_le_bytes(head)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum Transport {
    Iceoryx2,
    Uds,
    Pipe,
}

#[derive(Debug, Parser)]
#[command(about = "one-way latency of a 200-byte message: iceoryx2, a Unix socket, a pipe")]
struct Args {
    /// Measured round trips per transport.
    #[arg(long, default_value_t = 100_000)]
    round_trips: u64,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// (internal) Be the echoing process of this transport.
    #[arg(long, hide = true)]
    pong: Option<Transport>,
    /// (internal) The socket to connect to.
    #[arg(long, hide = true)]
    socket: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct Report {
    round_trips: u64,
    message_bytes: usize,
    iceoryx2: Latencies,
    uds: Latencies,
    pipe: Latencies,
    iceoryx2_oneway_p50_us: f64,
    uds_oneway_p50_us: f64,
    pipe_oneway_p50_us: f64,
    /// p50 of the Unix socket over iceoryx2's.
    uds_over_iceoryx2: f64,
    /// CPU time the hypervisor took meanwhile, %.
    steal_percent: f64,
}

fn main() {
    let args = Args::parse();
    if let Some(transport) = args.pong {
        pong(transport, args.socket.as_ref());
        return;
    }
    let n = args.round_trips;
    let cpu = CpuTimes::now();
    let iceoryx2 = Latencies::of(&ping_iceoryx2(n));
    let uds = Latencies::of(&ping_uds(n));
    let pipe = Latencies::of(&ping_pipe(n));
    let report = Report {
        round_trips: n,
        message_bytes: SIZE,
        iceoryx2_oneway_p50_us: iceoryx2.p50_us,
        uds_oneway_p50_us: uds.p50_us,
        pipe_oneway_p50_us: pipe.p50_us,
        uds_over_iceoryx2: uds.p50_us / iceoryx2.p50_us,
        steal_percent: cpu.steal_percent_since(),
        iceoryx2,
        uds,
        pipe,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return;
    }
    println!("{n} round trips of {SIZE} bytes between two processes; one way, µs:");
    println!("{}", Latencies::header());
    println!("{}", report.iceoryx2.row("iceoryx2 (busy-polled)"));
    println!("{}", report.uds.row("Unix domain socket"));
    println!("{}", report.pipe.row("pipe"));
    println!(
        "Unix socket / iceoryx2 at p50: {:.1}× (bar ≥ 5×); iceoryx2 p50 {:.2} µs (bar < 2 µs); {:.1} % of the CPU time stolen by the host",
        report.uds_over_iceoryx2, report.iceoryx2_oneway_p50_us, report.steal_percent
    );
}

/// Starts this binary as the echoing side of `transport`.
fn start_pong(transport: Transport, configure: impl FnOnce(&mut Command)) -> Child {
    let mut command = Command::new(std::env::current_exe().expect("the benchmark's path"));
    command.arg("--pong").arg(
        transport
            .to_possible_value()
            .expect("a named transport")
            .get_name(),
    );
    configure(&mut command);
    command.spawn().expect("the pong process starts")
}

/// Times `n` round trips of `round_trip` after the warm-up; one-way = half of each.
fn measure(n: u64, mut round_trip: impl FnMut(u64)) -> Histogram<u64> {
    let mut h = histogram();
    for sequence in 1..=WARM_UP + n {
        let start = Instant::now();
        round_trip(sequence);
        let one_way = start.elapsed().as_nanos() as u64 / 2;
        if sequence > WARM_UP {
            let _ = h.record(one_way.max(1));
        }
    }
    h
}

fn ping_iceoryx2(n: u64) -> Histogram<u64> {
    let domain = Domain::new("ipc");
    let node = open_node_with_prefix("ipc_ping", Some(&domain.prefix)).expect("a node");
    let ping = PING.publisher(&node).expect("a publisher");
    let pong = PONG.subscriber(&node).expect("a subscriber");
    let mut child = start_pong(Transport::Iceoryx2, |c| {
        c.env(PREFIX_VARIABLE, &domain.prefix);
    });
    // Until the pong process has connected, pings go nowhere: send until one comes back.
    let connected = Instant::now() + Duration::from_secs(10);
    'connect: while Instant::now() < connected {
        let _ = ping.update_connections();
        ping.send_copy(Message::new(0)).expect("ping");
        let wait = Instant::now() + Duration::from_millis(1);
        while Instant::now() < wait {
            if let Ok(Some(_)) = pong.receive() {
                break 'connect;
            }
        }
    }
    while let Ok(Some(_)) = pong.receive() {}
    let h = measure(n, |sequence| {
        ping.send_copy(Message::new(sequence)).expect("ping");
        loop {
            if let Ok(Some(m)) = pong.receive()
                && m.sequence == sequence
            {
                return;
            }
            std::hint::spin_loop();
        }
    });
    ping.send_copy(Message::new(STOP)).expect("stop");
    let _ = child.wait();
    h
}

/// Round trips over a byte stream: write the message, read its echo.
fn measure_stream(n: u64, to: &mut impl Write, from: &mut impl Read) -> Histogram<u64> {
    let mut buffer = [0; SIZE];
    measure(n, |sequence| {
        to.write_all(&Message::new(sequence).to_bytes())
            .expect("ping");
        from.read_exact(&mut buffer).expect("pong");
        debug_assert_eq!(Message::sequence_of(&buffer), sequence);
    })
}

fn ping_uds(n: u64) -> Histogram<u64> {
    let path = std::env::temp_dir().join(format!("rally-ipc-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).expect("a socket");
    let mut child = start_pong(Transport::Uds, |c| {
        c.arg("--socket").arg(&path);
    });
    let (stream, _) = listener.accept().expect("the pong process connects");
    let h = measure_stream(
        n,
        &mut stream.try_clone().expect("a second handle"),
        &mut &stream,
    );
    drop(stream);
    let _ = child.wait();
    let _ = std::fs::remove_file(&path);
    h
}

fn ping_pipe(n: u64) -> Histogram<u64> {
    let mut child = start_pong(Transport::Pipe, |c| {
        c.stdin(Stdio::piped()).stdout(Stdio::piped());
    });
    let mut to_child = child.stdin.take().expect("the child's stdin");
    let mut from_child = child.stdout.take().expect("the child's stdout");
    let h = measure_stream(n, &mut to_child, &mut from_child);
    drop(to_child);
    let _ = child.wait();
    h
}

/// The echoing process: every message straight back until the stop message or EOF.
fn pong(transport: Transport, socket: Option<&PathBuf>) {
    match transport {
        Transport::Iceoryx2 => {
            let node = open_node("ipc_pong").expect("a node");
            let ping = PING.subscriber(&node).expect("a subscriber");
            let pong = PONG.publisher(&node).expect("a publisher");
            let parent = std::os::unix::process::parent_id();
            for polls in 0u64.. {
                match ping.receive() {
                    Ok(Some(m)) if m.sequence == STOP => return,
                    Ok(Some(m)) => {
                        let _ = pong.send_copy(*m);
                    }
                    // Now and then: a pinging process that died leaves no spinning orphan.
                    Ok(None)
                        if polls % (1 << 20) == 0
                            && std::os::unix::process::parent_id() != parent =>
                    {
                        return;
                    }
                    Ok(None) => std::hint::spin_loop(),
                    Err(_) => return,
                }
            }
        }
        Transport::Uds => {
            let path = socket.expect("--socket with --pong uds");
            let mut stream = UnixStream::connect(path).expect("the socket");
            echo(
                &mut stream.try_clone().expect("a second handle"),
                &mut stream,
            );
        }
        Transport::Pipe => echo(&mut std::io::stdin().lock(), &mut std::io::stdout().lock()),
    }
}

fn echo(from: &mut impl Read, to: &mut impl Write) {
    let mut buffer = [0; SIZE];
    while from.read_exact(&mut buffer).is_ok() {
        if to.write_all(&buffer).and_then(|()| to.flush()).is_err() {
            return;
        }
    }
}
