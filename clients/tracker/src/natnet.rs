//! The OptiTrack NatNet source of `rally tracker`: FrameOfData datagrams (message id 7)
//! from Motive, multicast on 239.255.42.99:1511 or unicast, decoded by the `natnet`
//! crate (its decoder covers NatNet 3.0–4.1, and it ships a synthetic server for tests).
//! The ball is one marker, turned into rally's world frame and stamped with its camera
//! mid-exposure on the backend's clock: the frame's own mid-exposure → transmit ticks
//! give the latency inside Motive, and the backend's joint states, the clock every
//! rally message runs on, map this machine's receipt time onto it.

use std::net::{Ipv4Addr, SocketAddrV4};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use nalgebra::{Matrix3, Vector3};
use natnet::net::{CommandClient, DataClient, MIN_DATA_BUFFER};
use natnet::{Decoder, FrameOfData, FrameTiming, Message, Version};
use rally_ipc::services;

use crate::Publish;
use rally_ipc::{Node, ipc_failure};
use rally_program::args::finite_numbers;
use rally_program::failure::Failure;

/// A labeled marker's params bit: not seen in this frame.
const OCCLUDED: u16 = 0x01;
/// A camera-to-transmit latency above this is a clock mix-up, not a latency, s.
const LATENCY_LIMIT: f64 = 0.5;

/// Which axis of Motive's frame points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Up {
    /// Motive's default: x, y up, z (right-handed); rally's world is z up.
    Y,
    Z,
}

#[derive(Clone, Debug, clap::Args)]
pub struct NatNetArgs {
    /// Motive's address: the command port (1510) answers the handshake, which gives the
    /// protocol version, the clock frequency and the data channel.
    #[arg(long)]
    natnet_server: Option<Ipv4Addr>,
    /// The NatNet protocol version, MAJOR.MINOR (3.0–4.1), without --natnet-server.
    #[arg(long, default_value = "4.1")]
    natnet_version: String,
    /// Motive's high-resolution clock, Hz, without --natnet-server; 0 stamps each frame
    /// at its receipt.
    #[arg(long, default_value_t = 0)]
    natnet_clock_hz: u64,
    /// The multicast group of the data channel.
    #[arg(long, default_value = "239.255.42.99")]
    natnet_group: Ipv4Addr,
    /// Receive the data channel unicast instead.
    #[arg(long)]
    natnet_unicast: bool,
    #[arg(long, default_value_t = 1511)]
    natnet_port: u16,
    /// The local interface to receive on.
    #[arg(long, default_value = "0.0.0.0")]
    natnet_interface: Ipv4Addr,
    /// The ball's marker id; without it, the seen marker nearest the last one.
    #[arg(long)]
    natnet_marker: Option<i32>,
    /// Which axis of Motive's frame is up.
    #[arg(long, value_enum, default_value_t = Up::Y)]
    natnet_up: Up,
    /// Where Motive's origin is in rally's world frame, m.
    #[arg(long, value_parser = finite_numbers::<3>, default_value = "0,0,0", allow_hyphen_values = true)]
    natnet_origin: [f64; 3],
}

/// Picks the ball among a frame's markers and puts it in rally's world frame.
#[derive(Clone, Debug)]
pub struct BallPicker {
    marker: Option<i32>,
    rotation: Matrix3<f64>,
    origin: Vector3<f64>,
    last: Option<Vector3<f64>>,
}

impl BallPicker {
    pub fn new(marker: Option<i32>, up: Up, origin: Vector3<f64>) -> Self {
        let rotation = match up {
            // A quarter turn about x: Motive's y (up) becomes z, its z becomes −y.
            Up::Y => Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0),
            Up::Z => Matrix3::identity(),
        };
        Self {
            marker,
            rotation,
            origin,
            last: None,
        }
    }

    /// The ball in the world frame: the marker with the chosen id if it was seen, else
    /// of the seen markers (labeled ones not occluded, and the legacy unlabeled list) the
    /// one nearest the last ball, or the first.
    pub fn pick(&mut self, frame: &FrameOfData) -> Option<Vector3<f64>> {
        let seen = frame
            .labeled_markers
            .iter()
            .filter(|m| m.params & OCCLUDED == 0)
            .filter(|m| self.marker.is_none_or(|id| m.id == id))
            .map(|m| m.position);
        let unlabeled = frame
            .other_markers
            .iter()
            .copied()
            .filter(|_| self.marker.is_none());
        let world = |p: [f32; 3]| {
            self.rotation * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + self.origin
        };
        let candidates = seen.chain(unlabeled).map(world);
        let ball = match self.last {
            Some(last) => candidates.min_by(|a, b| (a - last).norm().total_cmp(&(b - last).norm())),
            None => candidates.into_iter().next(),
        }?;
        self.last = Some(ball);
        Some(ball)
    }
}

/// How long Motive held the frame from the cameras' mid-exposure to its transmission, s:
/// the ticks between the two over the clock's frequency; 0 without a frequency or
/// timestamps (NatNet before 3.0), or when the difference is not a plausible latency.
pub fn motive_latency(timing: &FrameTiming, clock_hz: u64) -> f64 {
    if clock_hz == 0 || timing.camera_mid_exposure == 0 {
        return 0.0;
    }
    let Some(ticks) = timing.transmit.checked_sub(timing.camera_mid_exposure) else {
        return 0.0;
    };
    let latency = ticks as f64 / clock_hz as f64;
    if latency <= LATENCY_LIMIT {
        latency
    } else {
        0.0
    }
}

/// This machine's monotonic clock onto the backend's, from its latest joint state.
struct BackendClock {
    started: Instant,
    /// The latest state's stamp, and when (on `started`'s clock) it arrived.
    anchor: Option<(u64, Duration)>,
}

impl BackendClock {
    fn at(&self, when: Instant) -> Option<u64> {
        let (stamp, received) = self.anchor?;
        let since = when.duration_since(self.started).saturating_sub(received);
        Some(stamp + since.as_nanos() as u64)
    }
}

/// The protocol version, Motive's clock frequency and the data channel: from the
/// handshake with --natnet-server, else from the flags.
fn connection(args: &NatNetArgs) -> Result<(Version, u64, Ipv4Addr, u16), Failure> {
    let Some(server) = args.natnet_server else {
        let version = parse_version(&args.natnet_version)?;
        return Ok((
            version,
            args.natnet_clock_hz,
            args.natnet_group,
            args.natnet_port,
        ));
    };
    let mut client = CommandClient::bind(args.natnet_interface, SocketAddrV4::new(server, 1510))
        .map_err(|e| Failure::Failed(anyhow!("the NatNet command socket: {e}")))?;
    let info = client
        .connect_handshake(Duration::from_secs(2))
        .map_err(|e| Failure::Failed(anyhow!("the NatNet handshake with {server}: {e}")))?;
    rally_program::errln!(
        "rally tracker: {} {:?}, NatNet {:?}, clock {} Hz",
        info.application_name,
        info.server_version,
        info.protocol_version,
        info.high_res_clock_frequency
    );
    Ok((
        info.protocol_version,
        info.high_res_clock_frequency,
        info.multicast_group(),
        info.connection.data_port,
    ))
}

fn parse_version(text: &str) -> Result<Version, Failure> {
    let bad = || {
        Failure::BadInput(anyhow!(
            "--natnet-version takes MAJOR.MINOR (3.0, 3.1, 4.0 or 4.1), got {text}"
        ))
    };
    let (major, minor) = text.split_once('.').ok_or_else(bad)?;
    let version = Version::new(
        major.parse().map_err(|_| bad())?,
        minor.parse().map_err(|_| bad())?,
        0,
        0,
    );
    version.validate().map_err(|_| bad())?;
    Ok(version)
}

/// Receives frames until `stop` (or `duration` of wall time) and publishes the ball.
/// A datagram that does not decode is counted and reported, never fatal.
pub fn run(
    node: &Node,
    args: &NatNetArgs,
    duration: Option<f64>,
    stop: &AtomicBool,
    publish: &mut Publish,
) -> Result<(), Failure> {
    let origin = Vector3::from(args.natnet_origin);
    let (version, clock_hz, group, port) = connection(args)?;
    let decoder = Decoder::new(version).map_err(|e| Failure::BadInput(anyhow!("{e}")))?;
    let client = if args.natnet_unicast {
        DataClient::bind_unicast(args.natnet_interface, port)
    } else {
        DataClient::bind_multicast(args.natnet_interface, group, port)
    }
    .map_err(|e| Failure::Failed(anyhow!("the NatNet data socket on port {port}: {e}")))?;
    client
        .set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|e| Failure::Failed(anyhow!("the NatNet data socket: {e}")))?;
    let states = services::JOINT_STATE.subscriber(node)?;
    let mut picker = BallPicker::new(args.natnet_marker, args.natnet_up, origin);
    let mut clock = BackendClock {
        started: Instant::now(),
        anchor: None,
    };
    let mut buffer = vec![0u8; MIN_DATA_BUFFER];
    let (mut undecodable, mut unclocked) = (0u64, 0u64);
    let end = duration.map(|d| clock.started + Duration::from_secs_f64(d));
    while !stop.load(Ordering::SeqCst) && end.is_none_or(|end| Instant::now() < end) {
        while let Some(state) = states
            .receive()
            .map_err(ipc_failure("receiving the joint state"))?
        {
            clock.anchor = Some((state.timestamp_ns, clock.started.elapsed()));
        }
        let length = match client.recv(&mut buffer) {
            Ok((length, _)) => length,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(e) => return Err(Failure::Failed(anyhow!("receiving NatNet data: {e}"))),
        };
        let received = Instant::now();
        let decoded = match decoder.parse(&buffer[..length]) {
            Ok(decoded) => decoded,
            Err(e) => {
                undecodable += 1;
                if undecodable.is_power_of_two() {
                    rally_program::errln!(
                        "rally tracker: a NatNet datagram did not decode ({undecodable} so far): {e}"
                    );
                }
                continue;
            }
        };
        let Message::FrameOfData(frame) = decoded.message() else {
            continue;
        };
        let Some(ball) = picker.pick(frame) else {
            continue;
        };
        let Some(now) = clock.at(received) else {
            unclocked += 1;
            if unclocked.is_power_of_two() {
                rally_program::errln!(
                    "rally tracker: no joint state from the backend yet, so no clock to stamp frames on ({unclocked} dropped)"
                );
            }
            continue;
        };
        let latency = (motive_latency(&frame.timing, clock_hz) * 1e9) as u64;
        publish(now.saturating_sub(latency), &ball)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use natnet::{LabeledMarker, RawSection};

    fn timing(camera_mid_exposure: u64, transmit: u64) -> FrameTiming {
        FrameTiming {
            timecode: 0,
            timecode_subframe: 0,
            timestamp: 0.0,
            camera_mid_exposure,
            camera_data_received: 0,
            transmit,
            precision_timestamp_secs: 0,
            precision_timestamp_fractional_secs: 0,
        }
    }

    fn frame(markers: &[(i32, [f32; 3], u16)]) -> FrameOfData {
        let empty = || RawSection {
            count: 0,
            payload: Vec::new(),
        };
        FrameOfData {
            frame_number: 1,
            marker_sets: Vec::new(),
            other_markers: Vec::new(),
            rigid_bodies: Vec::new(),
            skeletons: empty(),
            assets: empty(),
            force_plates: empty(),
            devices: empty(),
            timing: timing(0, 0),
            params: 0,
            labeled_markers: markers
                .iter()
                .map(|&(id, position, params)| LabeledMarker {
                    id,
                    position,
                    size: 0.04,
                    params,
                    residual: 0.0,
                })
                .collect(),
        }
    }

    #[test]
    fn y_up_becomes_z_up_and_the_origin_shifts() {
        let mut picker = BallPicker::new(None, Up::Y, Vector3::new(1.0, 2.0, 0.5));
        let ball = picker.pick(&frame(&[(1, [0.25, 1.5, -0.75], 0)])).unwrap();
        // Motive (x, y up, z) → rally (x, −z, y), then the origin.
        assert_eq!(ball, Vector3::new(1.25, 2.75, 2.0));
    }

    #[test]
    fn the_chosen_marker_or_the_nearest_seen_one_is_the_ball() {
        let markers = [
            (3, [0.0, 1.0, 0.0], 0),
            (4, [2.0, 1.0, 0.0], 0),
            (5, [0.1, 1.0, 0.0], OCCLUDED),
        ];
        let mut by_id = BallPicker::new(Some(4), Up::Z, Vector3::zeros());
        assert_eq!(by_id.pick(&frame(&markers)).unwrap().x, 2.0);
        assert!(by_id.pick(&frame(&[(5, [0.0; 3], 0)])).is_none());
        let mut nearest = BallPicker::new(None, Up::Z, Vector3::zeros());
        nearest.pick(&frame(&[(9, [1.9, 1.0, 0.0], 0)]));
        assert_eq!(nearest.pick(&frame(&markers)).unwrap().x, 2.0);
        // The occluded marker is never the ball, even when nearest.
        nearest.pick(&frame(&[(9, [0.1, 1.0, 0.0], 0)]));
        assert_eq!(nearest.pick(&frame(&markers)).unwrap().x, 0.0);
    }

    #[test]
    fn motive_latency_is_the_ticks_over_the_frequency() {
        let timing = timing(1_000_000, 1_045_000);
        assert!((motive_latency(&timing, 10_000_000) - 0.0045).abs() < 1e-12);
        assert_eq!(motive_latency(&timing, 0), 0.0);
        let backwards = self::timing(1_000_000, 10);
        assert_eq!(motive_latency(&backwards, 10_000_000), 0.0);
        assert_eq!(motive_latency(&timing, 10), 0.0, "4500 s is no latency");
    }

    #[test]
    fn versions_are_checked() {
        assert!(parse_version("4.1").is_ok());
        assert!(parse_version("3.0").is_ok());
        for bad in ["5.0", "4", "four.one", ""] {
            assert!(parse_version(bad).is_err(), "{bad}");
        }
    }
}
