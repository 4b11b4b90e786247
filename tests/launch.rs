//! `rally launch` and `rally tracker` against a running `rally-sim`: real processes over
//! real shared memory, each test in its own iceoryx2 domain.

use std::process::Output;
use std::time::Duration;

use rally_testkit::{Domain, Process};
use serde_json::Value;

/// `rally-sim --realtime` in `domain`, given 300 ms to open its ports.
fn sim(domain: &Domain) -> Process {
    let sim = domain.start("rally-sim", &["--realtime"]);
    std::thread::sleep(Duration::from_millis(300));
    sim
}

fn json(output: &Output) -> Value {
    rally_testkit::success("rally", output);
    serde_json::from_slice(&output.stdout).expect("one JSON object")
}

fn number(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

#[test]
fn rally_launch_reports_the_throws_events() {
    let domain = Domain::new("launch");
    let _sim = sim(&domain);
    let report = json(&domain.rally(&["launch", "--target=-0.4,0.9", "--seed", "4", "--json"]));
    assert_eq!(number(&report["k"]), 0.11);
    let radius = number(&report["radius"]);
    let launch = &report["launch"];
    assert!(
        number(&launch["p"][0]) > 3.0 && number(&launch["v"][0]) < 0.0,
        "{report}"
    );
    let crossing = &report["crossing"];
    assert!((number(&crossing["p"][0]) - 0.6).abs() < 1e-9, "{report}");
    assert!(
        (number(&crossing["p"][1]) + 0.4).abs() < 0.01
            && (number(&crossing["p"][2]) - 0.9).abs() < 0.01,
        "{report}"
    );
    assert!(number(&crossing["t"]) > number(&launch["t"]));
    let landing = &report["landing"];
    assert!(
        (number(&landing["p"][2]) - radius).abs() < 1e-12,
        "{report}"
    );
    assert!(number(&landing["t"]) > number(&crossing["t"]));
    assert!(
        report["contact"].is_null(),
        "the racket at rest is 0.5 m away from this ball: {report}"
    );
    // Without a sim there is no answer, and it says so.
    let lonely = Domain::new("nosim");
    let output = lonely.rally(&["launch"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("is rally-sim running"));
}

/// `--spin`: the ball leaves spinning at the rate asked, about the axis its kind says
/// (topspin: horizontal, across the launcher's line of flight), and still crosses where
/// it was aimed — the
/// launcher aims through the Magnus force, so a topspin ball must leave higher than the
/// same throw without spin, which the Magnus force would not pull down.
#[test]
fn rally_launch_spins_the_ball_and_still_crosses_where_aimed() {
    let domain = Domain::new("launch_spin");
    let _sim = sim(&domain);
    let throw = |spin: &str| {
        json(&domain.rally(&[
            "launch",
            "--target=-0.2,1.0",
            "--seed",
            "5",
            "--spin",
            spin,
            "--json",
        ]))
    };
    let (spun, plain) = (throw("topspin:150"), throw("none:0"));
    let w: Vec<f64> = (0..3).map(|i| number(&spun["spin"][i])).collect();
    let v: Vec<f64> = (0..3).map(|i| number(&spun["launch"]["v"][i])).collect();
    // Topspin about ẑ × (−x̂), the launcher's direction of flight: −ŷ.
    assert!(
        w[0].abs() < 1e-9 && (w[1] + 150.0).abs() < 1e-9 && w[2].abs() < 1e-9,
        "{spun}"
    );
    for report in [&spun, &plain] {
        let crossing = &report["crossing"]["p"];
        assert!(
            (number(&crossing[1]) + 0.2).abs() < 0.01 && (number(&crossing[2]) - 1.0).abs() < 0.01,
            "{report}"
        );
    }
    assert!(
        v[2] > number(&plain["launch"]["v"][2]) + 0.1,
        "topspin leaves higher: {spun} vs {plain}"
    );
    assert_eq!(number(&plain["spin"][0]), 0.0);
    let bad = domain.rally(&["launch", "--spin", "curl:100"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("curl"));
}

/// The sim source: frames on the 120 Hz grid of the sim clock with the configured noise
/// and dropout rate; a replay of the recording publishes exactly the same observations.
#[test]
fn the_tracker_feed_has_its_noise_model_and_replays_exactly() {
    let domain = Domain::new("tracker");
    let _sim = sim(&domain);
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("feed.csv");
    let mut tracker = domain
        .command("rally", &[])
        .args([
            "tracker",
            "--source",
            "sim",
            "--sigma",
            "0.003",
            "--dropout",
            "0.2",
            "--duration",
            "5.5",
            "--record",
        ])
        .arg(&recording)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    for seed in ["1", "2", "3"] {
        json(&domain.rally(&["launch", "--seed", seed, "--json"]));
    }
    assert!(tracker.wait().unwrap().success());
    let rows = read(&recording);
    assert!(rows.len() > 150, "{} observations", rows.len());
    let period = 1.0 / 120.0;
    for (t, _) in &rows {
        let k = (t / period).round();
        assert!(
            (t - k * period).abs() < 2e-9,
            "t = {t} is off the camera grid"
        );
    }
    // Runs of consecutive frames (one ball each, split at gaps): dropped frames and
    // second differences, whose noise part has variance 6σ² per axis.
    let (mut expected, mut seen, mut second) = (0usize, 0usize, Vec::new());
    {
        let frames: Vec<(i64, [f64; 3])> = rows
            .iter()
            .map(|(t, p)| ((t / period).round() as i64, *p))
            .collect();
        let mut start = 0;
        for i in 1..=frames.len() {
            // A gap of more than 10 frames, or a jump, is a new ball.
            let jump = |i: usize| (0..3).any(|a| (frames[i].1[a] - frames[i - 1].1[a]).abs() > 0.3);
            if i == frames.len() || frames[i].0 - frames[i - 1].0 > 10 || jump(i) {
                let run = &frames[start..i];
                expected += (run[run.len() - 1].0 - run[0].0 + 1) as usize;
                seen += run.len();
                for w in run.windows(3) {
                    if w[1].0 == w[0].0 + 1 && w[2].0 == w[1].0 + 1 {
                        for axis in 0..3 {
                            second.push(w[2].1[axis] - 2.0 * w[1].1[axis] + w[0].1[axis]);
                        }
                    }
                }
                start = i;
            }
        }
    }
    let dropped = 1.0 - seen as f64 / expected as f64;
    assert!(
        (dropped - 0.2).abs() < 0.07,
        "dropped {dropped} of {expected} frames"
    );
    // The median absolute deviation, robust to the few triples a bounce or a new launch
    // spans: σ_second = 1.4826·MAD, and σ_second² = 6σ².
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let centre = median(&mut second.clone());
    let mut deviations: Vec<f64> = second.iter().map(|d| (d - centre).abs()).collect();
    let sigma = 1.4826 * median(&mut deviations) / 6f64.sqrt();
    assert!(
        (sigma - 0.003).abs() < 0.0006,
        "σ {sigma} from {} second differences",
        second.len()
    );
    // Replay: what it publishes, recorded again, is the recording.
    let again = dir.path().join("again.csv");
    let output = domain.rally(&[
        "tracker",
        "--source",
        "replay",
        recording.to_str().unwrap(),
        "--record",
        again.to_str().unwrap(),
    ]);
    rally_testkit::success("rally tracker", &output);
    assert_eq!(
        std::fs::read_to_string(&recording).unwrap(),
        std::fs::read_to_string(&again).unwrap()
    );
}

fn read(path: &std::path::Path) -> Vec<(f64, [f64; 3])> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
            (v[0], [v[1], v[2], v[3]])
        })
        .collect()
}
