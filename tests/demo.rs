//! `rally demo` end to end in lockstep: rally-sim, rally tracker and rallyd as real
//! processes over real shared memory (the demo gives them a domain of its own), with a
//! policy learnt by `rally learn`.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use rally_testkit::fixtures::{QUICK_PRIOR, learn_config};
use serde_json::Value;

fn rally(args: &[&str]) -> Output {
    rally_testkit::run("rally", args)
}

fn last_json(output: &Output) -> Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&output.stderr)))
}

/// The quick prior's policy (`rally learn --algo model` on [`QUICK_PRIOR`]), fitted once
/// for every test here that plays it, in cargo's scratch folder for this run.
fn quick_model() -> &'static str {
    static MODEL: OnceLock<String> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("quick-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let quick = learn_config(&dir, QUICK_PRIOR);
        learn(&dir, "model.json", &["--algo", "model", "--config", &quick])
    })
}

/// A policy from `rally learn` with `args`, written into `dir`.
fn learn(dir: &Path, name: &str, args: &[&str]) -> String {
    let out = dir.join(name).to_string_lossy().into_owned();
    let mut all = vec![
        "learn",
        "--eval-balls",
        "200",
        "--out",
        &out,
        "--quiet",
        "--json",
    ];
    all.extend_from_slice(args);
    let learned = rally(&all);
    rally_testkit::success("rally learn", &learned);
    out
}

fn demo(dir: &Path, policy: &str, throws: &str) -> Value {
    let out = dir.join(format!("demo-{throws}-{}", policy.len()));
    demo_in(&out, policy, throws, &[])
}

/// `rally demo` in lockstep with `args` besides, its output in `out`.
fn demo_in(out: &Path, policy: &str, throws: &str, args: &[&str]) -> Value {
    let folder = out.to_string_lossy();
    let mut all = vec![
        "demo",
        "--lockstep",
        "--throws",
        throws,
        "--policy",
        policy,
        "--json",
        "--quiet",
        "--out",
        &folder,
    ];
    all.extend_from_slice(args);
    let run = rally(&all);
    rally_testkit::success("rally demo", &run);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        !stderr.contains("stays in /dev/shm"),
        "the demo left its shared memory: {stderr}"
    );
    for figure in ["hitting_plane.png", "landing.png", "balls.csv"] {
        assert!(out.join(figure).exists(), "{figure} written");
    }
    last_json(&run)
}

/// The contact-aware prior's strokes return what the ProMP's mean stroke (θ = 0, where the
/// thesis's learners start) does not: its face, tilted for the mean ball, sends the
/// others into the net or out.
#[test]
fn the_priors_strokes_return_balls_over_the_net_through_the_whole_stack() {
    let dir = tempfile::tempdir().unwrap();
    let model = quick_model();
    let mean_dir = tempfile::tempdir().unwrap();
    let config = learn_config(mean_dir.path(), "start = \"promp-mean\"");
    let mean = learn(
        dir.path(),
        "mean.json",
        &["--iterations", "1", "--config", &config],
    );
    let throws = "20";
    let with_model = demo(dir.path(), model, throws);
    let with_mean = demo(dir.path(), &mean, throws);
    let returns = |v: &Value| v["returns"].as_u64().unwrap();
    for run in [&with_model, &with_mean] {
        assert_eq!(run["throws"].as_u64(), Some(20));
        assert_eq!(run["faults"].as_u64(), Some(0), "{run}");
        assert_eq!(
            run["overruns"].as_u64(),
            Some(0),
            "lockstep never overruns: {run}"
        );
    }
    assert!(
        // Measured: 99-99.5 % of 200 balls returned on 1024 features, 20 of these 20 on
        // the 800 the test fits; 18 leaves two balls for the stack's variation.
        returns(&with_model) >= returns(&with_mean) + 4 && returns(&with_model) >= 18,
        "model {with_model}\nProMP mean {with_mean}"
    );
    // rallyd judges each hit from its tracker's outgoing track alone; the sim's rapier
    // flight is the truth it is checked against. The mean's two or three hits include
    // balls short, out and into the net, so both answers are tried; one of them may
    // graze the net, which rallyd's flight model does not know, so one disagreement is
    // allowed on a run of few hits.
    // rallyd flies each landing on from the first 0.5 s of its outgoing track: over 50
    // balls its median was 6-8 mm from the sim's (0.2 s of track gave 4-8 cm), so 5 cm;
    // over two or three hits a median says nothing, so it is held only on runs of ten
    // or more.
    for run in [&with_model, &with_mean] {
        let hits = run["hits"].as_u64().unwrap() as f64;
        if hits == 0.0 {
            continue; // nothing to judge
        }
        let disagree = ((1.0 - run["judged_agree"].as_f64().unwrap()) * hits).round();
        // None when no hit landed where both saw it (the mean's may all go into the net).
        let off = run["judged_landing_error_m"].as_f64();
        assert!(
            disagree <= (0.1 * hits).max(1.0),
            "rallyd's judgement differs from the sim's on {disagree} hits: {run}"
        );
        assert!(
            hits < 10.0 || off.is_some_and(|off| off < 0.05),
            "rallyd's landings {off:?} m from the sim's: {run}"
        );
    }
}

/// In the lab world (config/worlds/lab.toml) the policy lands far from τ_des; `--online
/// --learner aim` runs the aim learner beside the stack on rallyd's reports alone. The
/// first ten balls play the uncorrected aim (measured: a median 0.7 m from τ_des, the prior's), the last
/// twenty of sixty the corrected one (0.2 m quiet, 0.39 m after fewer corrections with
/// both cores busy): under 0.7 of the first's (the prior alone: 0.95). Meanwhile rallyd
/// learns the lab's drag from its own tracks.
#[test]
fn online_the_aim_closes_the_gap_of_a_world_unlike_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let policy = quick_model();
    let out = dir.path().join("online");
    let run = online_in_the_lab(&out, &["--learner", "aim", "--policy", policy], "60");
    rally_testkit::success("rally demo --online", &run);
    let run = last_json(&run);
    let curve = run["learning_curve"].as_array().expect("a learning curve");
    assert_eq!(curve.len(), 3, "{run}");
    let version = |w: &Value| w["policy_version"].as_u64().unwrap();
    assert!(
        version(&curve[1]) > version(&curve[0]),
        "the learner pushed: {run}"
    );
    let errors = landing_errors(&out);
    let (first, last) = (median_of(&errors[..10]), median_of(&errors[40..]));
    assert!(
        last < 0.7 * first,
        "the aim's correction brought the landings nearer: first ten {first} m, last twenty \
         {last} m; {run}"
    );
    assert_eq!(run["online"], "aim");
    assert!(out.join("learning.png").exists() && out.join("learned.json").exists());
    // rallyd learnt the world's drag from its own tracks: the lab's k is 1.27 times the
    // preset's 0.11 1/m.
    let (k, balls) = (
        run["drag_prior"][0].as_f64(),
        run["drag_prior_balls"].as_u64(),
    );
    assert!(
        k.is_some_and(|k| (k - 1.27 * 0.11).abs() < 0.05 * 1.27 * 0.11) && balls >= Some(5),
        "rallyd's drag prior {k:?} from {balls:?} balls: {run}"
    );
}

/// rallyd learns how late the arm follows its setpoints and plays the strokes that much
/// early. The truth is the world's own command delay: in a world whose commands reach the
/// motors 10 ms late (and nothing else unlike the model), the lag rallyd learns is the
/// nominal arm's plus 10 ms (measured over four runs: 2.00 and 11.87–11.93 ms). Played
/// ahead, the racket meets the ball as near as in the nominal world, by rallyd's own view
/// at the planned hit (measured: 0.018 m nominal, 0.016–0.019 m late; with
/// `lead_commands = false` in the late world, 0.046 m).
#[test]
fn rallyd_learns_the_command_paths_lag_and_plays_ahead_of_it() {
    let dir = tempfile::tempdir().unwrap();
    let policy = quick_model();
    let world = dir.path().join("late.toml");
    std::fs::write(&world, "[world]\ncommand_delay_ms = 10.0\n").unwrap();
    let nominal_out = dir.path().join("nominal");
    let late_out = dir.path().join("late");
    let nominal = demo_in(&nominal_out, policy, "12", &[]);
    let late = demo_in(
        &late_out,
        policy,
        "12",
        &["--world", &world.to_string_lossy()],
    );
    let lag = |run: &Value| {
        let swings = run["command_lag_swings"].as_u64().unwrap_or(0);
        assert!(swings >= 8, "the lag from {swings} swings: {run}");
        run["command_lag"].as_f64().unwrap_or(f64::NAN)
    };
    let (nominal_lag, late_lag) = (lag(&nominal), lag(&late));
    assert!(
        ((late_lag - nominal_lag) - 0.010).abs() < 0.001,
        "the lag grew by {} ms with a 10 ms command delay ({nominal_lag} s to {late_lag} s)",
        (late_lag - nominal_lag) * 1e3
    );
    let racket_miss = |out: &Path| {
        let misses = racket_misses(out);
        let swung = misses.iter().flatten().count();
        assert!(swung >= 8, "{swung} swings recorded in {}", out.display());
        median_of(&misses)
    };
    let (nominal_miss, late_miss) = (racket_miss(&nominal_out), racket_miss(&late_out));
    println!(
        "command lag {:.2} ms nominal, {:.2} ms 10 ms late; racket from the ball at the hit \
         {nominal_miss:.3} m and {late_miss:.3} m",
        nominal_lag * 1e3,
        late_lag * 1e3
    );
    assert!(
        late_miss < nominal_miss + 0.01,
        "played ahead, the racket met the ball {late_miss} m from it at the planned hit \
         against {nominal_miss} m with no delay"
    );
}

/// Each episode's distance of the racket from the ball at the planned hit, as rallyd saw
/// them (its episode reports, episodes.jsonl in the demo's output folder `out`); None
/// for a ball not swung at.
fn racket_misses(out: &Path) -> Vec<Option<f64>> {
    let reports = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    reports
        .lines()
        .map(|line| {
            let report: Value = serde_json::from_str(line).ok()?;
            let point = |key: &str| -> Option<Vec<f64>> {
                report[key].as_array()?.iter().map(Value::as_f64).collect()
            };
            let (racket, ball) = (point("racket_at_hit")?, point("ball_at_hit")?);
            let squared = racket.iter().zip(&ball).map(|(r, b)| (r - b).powi(2));
            Some(squared.sum::<f64>().sqrt())
        })
        .collect()
}

/// `rally demo --online` with `args` in the lab world (config/worlds/lab.toml), lockstep,
/// `throws` balls at targets spread, its output in `out`.
fn online_in_the_lab(out: &Path, args: &[&str], throws: &str) -> Output {
    let world = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/worlds/lab.toml");
    let out = out.to_string_lossy();
    let mut all = vec![
        "demo",
        "--lockstep",
        "--targets",
        "--online",
        "--world",
        world,
        "--throws",
        throws,
        "--json",
        "--quiet",
        "--out",
        &out,
    ];
    all.extend_from_slice(args);
    rally(&all)
}

/// Each ball's landing distance from its τ_des when it was returned, by the sim's truth
/// (balls.csv in the demo's output folder `out`).
fn landing_errors(out: &Path) -> Vec<Option<f64>> {
    let csv = std::fs::read_to_string(out.join("balls.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let [returned, lx, ly, tx, ty] =
        ["returned", "landing_x", "landing_y", "target_x", "target_y"].map(column);
    lines
        .map(|line| {
            let cells: Vec<&str> = line.split(',').collect();
            let value = |k: usize| cells[k].parse::<f64>().ok();
            (cells[returned] == "true")
                .then(|| Some((value(lx)? - value(tx)?).hypot(value(ly)? - value(ty)?)))
                .flatten()
        })
        .collect()
}

/// The median of the values there are (landing errors, racket misses; None left out).
fn median_of(values: &[Option<f64>]) -> f64 {
    let mut e: Vec<f64> = values.iter().flatten().copied().collect();
    e.sort_by(f64::total_cmp);
    e[e.len() / 2]
}

/// `--learner calibrate` (the default) calibrates the model's unknowns on rallyd's
/// reports after 30 landings and re-plans the prior in the calibrated model. The truth is
/// the lab world's file: its strings' restitution × 0.9 and drag × 1.27, which the
/// kinematic model plays as they are (measured on 300 balls: 0.902 and 1.267 from 30
/// landings), so the calibration must find them; and the balls after the re-plan land
/// nearer than the first ten (measured: 0.45 m before, 0.12 m after).
#[test]
fn online_calibration_finds_the_worlds_physics_and_replans_the_prior() {
    // The re-plan's fit takes both cores for seconds: the wall-clock tests must not share
    // them with it (seen once: a real-time stack beside it missed its balls).
    let _serial = rally_testkit::Domain::timing();
    let dir = tempfile::tempdir().unwrap();
    let policy = quick_model();
    let config = learn_config(dir.path(), QUICK_PRIOR);
    let out = dir.path().join("calibrate");
    let given = ["--policy", policy, "--learn-config", &config];
    let run = online_in_the_lab(&out, &given, "70");
    rally_testkit::success("rally demo --online", &run);
    let run = last_json(&run);
    assert_eq!(run["online"], "calibrate");
    let log = std::fs::read_to_string(out.join("rally-learn.log")).unwrap();
    let found = |key: &str| -> f64 {
        let after = log
            .split(key)
            .nth(1)
            .unwrap_or_else(|| panic!("no {key:?}: {log}"));
        let number: String = after
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        number
            .parse()
            .unwrap_or_else(|e| panic!("{key:?} {number:?}: {e}; {log}"))
    };
    let (restitution, drag) = (found("restitution × "), found("drag × "));
    assert!(
        (restitution - 0.9).abs() < 0.05 && (drag - 1.27).abs() < 0.12,
        "calibrated restitution × {restitution}, drag × {drag}: {log}"
    );
    assert!(log.contains("re-planning the prior"), "{log}");
    let errors = landing_errors(&out);
    let (first, last) = (median_of(&errors[..10]), median_of(&errors[50..]));
    assert!(
        last < 0.6 * first,
        "the re-planned prior lands nearer: first ten {first} m, last twenty {last} m; \
         {run}; {log}"
    )
}

/// The pids of `parent`'s children named `name`, from /proc.
fn children(parent: u32, name: &str) -> Vec<i32> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid …
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let ppid = stat[close + 2..].split_whitespace().nth(1);
        if comm == name && ppid == Some(&parent.to_string()) {
            found.push(stat[..open].trim().parse().unwrap());
        }
    }
    found
}

#[test]
fn a_child_that_dies_mid_demo_ends_it_with_an_error_and_nothing_left_behind() {
    let dir = tempfile::tempdir().unwrap();
    // Any policy will do (the demo is stopped before it matters): the ProMP's mean stroke.
    let policy = dir.path().join("policy.json");
    let zero = serde_json::to_string(&rally_testkit::fixtures::zero_policy()).unwrap();
    std::fs::write(&policy, zero).unwrap();
    let policy = policy.to_string_lossy().into_owned();
    let mut demo = Command::new(rally_testkit::binary("rally"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args([
            "demo",
            "--lockstep",
            "--throws",
            "200",
            "--policy",
            &policy,
            "--quiet",
        ])
        .arg("--out")
        .arg(dir.path().join("demo"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the balls fly, kill rallyd.
    std::thread::sleep(Duration::from_secs(4));
    let rallyd = children(demo.id(), "rallyd");
    assert_eq!(rallyd.len(), 1, "the demo runs one rallyd");
    // SAFETY: kill(2) on a pid the demo started and still runs; no memory is touched.
    unsafe { libc::kill(rallyd[0], libc::SIGKILL) };
    let killed = Instant::now();
    let status = loop {
        if let Some(status) = demo.try_wait().unwrap() {
            break status;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(15),
            "the demo did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(demo.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("rallyd exited"), "{stderr}");
    assert!(children(demo.id(), "rally-sim").is_empty());
    let prefix = format!("rally_demo_{}_", demo.id());
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(&prefix))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}
