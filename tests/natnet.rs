//! `rally tracker --source natnet` as a real process: NatNet 4.1 FrameOfData datagrams,
//! built here byte by byte from the published layout (NatNet SDK 4.1, PacketClient),
//! sent over loopback UDP; the observations come back over real iceoryx2 in the test's
//! own domain, on the clock of joint states this test publishes as the backend.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use rally_ipc::messages::JointState;
use rally_ipc::services;
use rally_testkit::Domain;

/// Motive's clock in these frames, Hz, and the frames' exposure → transmit ticks: 40 ms,
/// long beside the loopback's delivery so a missing correction cannot pass.
const CLOCK_HZ: u64 = 1_000_000;
const HELD_TICKS: u64 = 40_000;

/// One FrameOfData datagram, NatNet 4.1: header (message id 7, payload bytes), frame
/// number, then each section as count and byte size — marker sets, legacy markers, rigid
/// bodies, skeletons, assets, labeled markers (id, x y z, size, params, residual: 26
/// bytes each), force plates, devices — then timecode, subframe, timestamp, camera
/// mid-exposure, data received, transmit, the precision timestamp, params, end of data.
fn frame_datagram(number: i32, marker: (i32, [f32; 3]), mid_exposure: u64) -> Vec<u8> {
    let mut p = Vec::new();
    p.extend(number.to_le_bytes());
    for _ in 0..5 {
        // marker sets, legacy markers, rigid bodies, skeletons, assets: empty.
        p.extend(0i32.to_le_bytes());
        p.extend(0i32.to_le_bytes());
    }
    p.extend(1i32.to_le_bytes());
    p.extend(26i32.to_le_bytes());
    p.extend(marker.0.to_le_bytes());
    for v in marker.1 {
        p.extend(v.to_le_bytes());
    }
    p.extend(0.04f32.to_le_bytes()); // size, m
    p.extend(0u16.to_le_bytes()); // params: seen, not occluded
    p.extend(0.0002f32.to_le_bytes()); // residual
    for _ in 0..2 {
        // force plates, devices: empty.
        p.extend(0i32.to_le_bytes());
        p.extend(0i32.to_le_bytes());
    }
    p.extend(0u32.to_le_bytes()); // timecode
    p.extend(0u32.to_le_bytes()); // subframe
    p.extend(1.5f64.to_le_bytes()); // timestamp, s
    p.extend(mid_exposure.to_le_bytes());
    p.extend((mid_exposure + 1_000).to_le_bytes()); // data received
    p.extend((mid_exposure + HELD_TICKS).to_le_bytes()); // transmit
    p.extend(0u32.to_le_bytes()); // precision timestamp, s
    p.extend(0u32.to_le_bytes()); // and its fraction
    p.extend(0u16.to_le_bytes()); // params
    p.extend(0i32.to_le_bytes()); // end of data
    let mut datagram = Vec::new();
    datagram.extend(7u16.to_le_bytes());
    datagram.extend((p.len() as u16).to_le_bytes());
    datagram.extend(p);
    datagram
}

#[test]
fn natnet_frames_become_observations_on_the_backends_clock() {
    let domain = Domain::new("natnet");
    let node = domain.node();
    let states = services::JOINT_STATE
        .publisher(&node)
        .expect("a state publisher");
    let observations = services::OBSERVATIONS
        .subscriber(&node)
        .expect("a subscriber");
    // The backend's clock: 7 s at the test's start.
    let start = Instant::now();
    let backend_ns = |at: Instant| 7_000_000_000 + at.duration_since(start).as_nanos() as u64;
    let publish_state = |sequence: u64| {
        let state = JointState {
            sequence,
            timestamp_ns: backend_ns(Instant::now()),
            ..JointState::ZERO
        };
        states.send_copy(state).expect("a state goes out");
    };

    let port = {
        // A free port for the tracker to bind.
        let probe = UdpSocket::bind("127.0.0.1:0").expect("a port");
        probe.local_addr().expect("an address").port()
    };
    let port = port.to_string();
    let clock_hz = CLOCK_HZ.to_string();
    let mut tracker = domain.start(
        "rally",
        &[
            "tracker",
            "--source",
            "natnet",
            "--natnet-unicast",
            "--natnet-interface",
            "127.0.0.1",
            "--natnet-port",
            &port,
            "--natnet-version",
            "4.1",
            "--natnet-clock-hz",
            &clock_hz,
            "--natnet-origin",
            "0.5,0,0",
            "--duration",
            "20",
        ],
    );
    let sender = UdpSocket::bind("127.0.0.1:0").expect("a sender");
    let target = format!("127.0.0.1:{port}");

    // Garbage first: counted and skipped, never fatal. Then frames, each with a
    // state just before, until one observation per frame has come back.
    let mut received = Vec::new();
    let until = Instant::now() + Duration::from_secs(15);
    let mut number = 0;
    while received.len() < 3 && Instant::now() < until {
        if let Ok(Some(status)) = tracker.0.try_wait() {
            panic!("rally tracker exited: {status}");
        }
        publish_state(number as u64 + 1);
        let _ = sender.send_to(&[7, 0, 200, 0, 1, 2, 3], &target);
        number += 1;
        let sent = Instant::now();
        let datagram = frame_datagram(number, (42, [0.25, 1.5, -0.75]), 1_000_000 * number as u64);
        sender
            .send_to(&datagram, &target)
            .expect("a datagram goes out");
        std::thread::sleep(Duration::from_millis(30));
        while let Some(o) = observations.receive().expect("receiving") {
            received.push((*o, sent));
        }
    }
    tracker.kill();

    assert!(
        received.len() >= 3,
        "{} observations came back",
        received.len()
    );
    for (o, sent) in &received {
        // Motive's (x, y up, z) is rally's (x, −z, y), then the origin.
        assert_eq!(o.position, [0.75, 0.75, 1.5]);
        // Stamped at the exposure: the receipt on the backend's clock less the 40 ms
        // Motive held the frame; the receipt follows the send within a few ms. The
        // tracker reads the backend's clock off the last state it received, which a
        // loaded machine delivers late: that moves the stamp a few ms either way (3 ms
        // early was seen beside a build), still far from the 40 ms held.
        let exposure = backend_ns(*sent) as i64 - (HELD_TICKS * 1_000_000_000 / CLOCK_HZ) as i64;
        let off = o.timestamp_ns as i64 - exposure;
        assert!(
            (-10_000_000..20_000_000).contains(&off),
            "stamped {off} ns after the exposure"
        );
    }
    let sequences: Vec<u64> = received.iter().map(|(o, _)| o.sequence).collect();
    assert!(
        sequences.windows(2).all(|w| w[1] == w[0] + 1),
        "{sequences:?}"
    );
}
