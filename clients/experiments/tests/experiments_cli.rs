//! The policy-search experiments as a user runs them: the real binary, its JSON lines,
//! checked against the thesis's findings and the toy's physics.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// `rally ARGS` from the repository root (the experiments on the hitting task read
/// config/), its stdout.
fn stdout(args: &[&str]) -> String {
    let output = rally_testkit::run("rally", args);
    rally_testkit::success(&format!("rally {args:?}"), &output);
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The same, its JSON lines.
fn json_lines(args: &[&str]) -> Vec<Value> {
    stdout(args)
        .lines()
        .map(|line| serde_json::from_str(line).expect("a JSON line"))
        .collect()
}

fn number(row: &Value, field: &str) -> f64 {
    row[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} in {row}"))
}

/// Figs. 3.4 and 4.9: risk aversion turns more arrows towards less exploration, and
/// moves the toy's best launch to a lower speed (Var[x₁] grows with speed, eq. 4.12);
/// risk seeking does the opposite.
#[test]
fn gradient_fields_lean_with_the_risk() {
    let cells = json_lines(&[
        "exp",
        "gradient-field",
        "--grid",
        "11",
        "--samples",
        "6000",
        "--json",
        "--quiet",
    ]);
    assert_eq!(cells.len(), 9 * 11 * 11);
    let panel = |figure: &str, algo: &str, sign: f64| -> Vec<&Value> {
        cells
            .iter()
            .filter(|c| {
                let gamma = number(c, "gamma");
                // f64::signum(0) is 1: compare the signs by hand.
                let side = if gamma > 0.0 {
                    1.0
                } else if gamma < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                c["figure"] == figure && c["algo"] == algo && side == sign
            })
            .collect()
    };
    for algo in ["pg", "npg"] {
        let shrinking = |sign: f64| {
            let cells = panel("linear", algo, sign);
            cells.iter().filter(|c| number(c, "dy") < 0.0).count() as f64 / cells.len() as f64
        };
        let (averse, neutral, seeking) = (shrinking(1.0), shrinking(0.0), shrinking(-1.0));
        assert!(
            averse >= neutral && neutral > seeking,
            "{algo}: share of arrows shrinking σ {averse} {neutral} {seeking}"
        );
    }
    let best_speed = |sign: f64| {
        let cells = panel("toy", "npg", sign);
        let best = cells
            .iter()
            .max_by(|a, b| number(a, "objective").total_cmp(&number(b, "objective")))
            .expect("cells");
        number(best, "x").hypot(number(best, "y"))
    };
    let (averse, neutral, seeking) = (best_speed(1.0), best_speed(0.0), best_speed(-1.0));
    assert!(
        averse < neutral && neutral < seeking,
        "best launch speeds {averse} {neutral} {seeking}"
    );
}

/// Contextual PPO learns to reach the 5 m target from random starts: the initial policy
/// (u = [3, 3] m/s everywhere) lands near 2 m, over 3 m short.
#[test]
fn contextual_ppo_learns_to_reach_the_target_from_any_start() {
    let runs = json_lines(&[
        "exp",
        "toy-contextual",
        "--gammas",
        "0.01",
        "--seeds",
        "1",
        "--iterations",
        "150",
        "--features",
        "20",
        "--json",
        "--quiet",
    ]);
    assert_eq!(runs.len(), 1);
    let (error, cost) = (number(&runs[0], "error"), number(&runs[0], "cost"));
    // Velocity noise 0.6 m/s alone costs about 0.5 m on average at the target.
    assert!(
        error.abs() < 0.25 && cost < 0.9,
        "error {error}, cost {cost}"
    );
}

/// CrKR and contextual REPS learn to hit from a few thousand episodes
/// — the untrained policy's mean (the ProMP's mean stroke) hits about one ball in
/// fifteen — and the experiment reports what it measured, run by run.
#[test]
fn sample_efficient_learners_learn_to_hit() {
    let runs = json_lines(&[
        "exp",
        "meta-learning",
        "--algos",
        "crkr,creps",
        "--episodes",
        "3000",
        "--seeds",
        "1",
        "--eval-balls",
        "300",
        "--json",
        "--quiet",
    ]);
    assert_eq!(runs.len(), 2);
    for run in &runs {
        let curve = run["curve"].as_array().expect("a curve");
        assert_eq!(
            curve.len(),
            4,
            "evaluated at 0, 1000, 2000, 3000 episodes: {run}"
        );
        let first = number(&curve[0], "hit_rate");
        let last = number(run, "hit_rate");
        assert!(first < 0.15, "untrained: {first}");
        // 69 % and 51 % when written, from 6 %; still climbing.
        assert!(last > 0.4, "{} after 3000 episodes: {last}", run["algo"]);
        assert!(last > number(&curve[1], "hit_rate"), "{run}");
        assert_eq!(number(run, "episodes"), 3000.0);
    }
}

/// With τ_des in the state, one policy moves its returns with the target
/// (here in depth, x: the direction PPO found); the policy learnt for the centre alone,
/// told the centre, lands in one place whatever the target. 40 000 episodes: at 20 000
/// PPO had not settled, and where it stopped hung on float-level changes to the task
/// (the strings' friction, or the same contact computed in another order).
#[test]
fn a_policy_told_the_target_lands_nearer_it() {
    let cells = json_lines(&[
        "exp",
        "targets",
        "--algo",
        "ppo",
        "--episodes",
        "40000",
        "--grid",
        "2",
        "--eval-balls",
        "200",
        "--json",
        "--quiet",
    ]);
    assert_eq!(cells.len(), 8, "2 policies × 4 targets");
    let of =
        |policy: &str| -> Vec<&Value> { cells.iter().filter(|c| c["policy"] == policy).collect() };
    let landing_x = |c: &Value| c["landing"][0].as_f64().expect("x");
    let target_x = |c: &Value| c["target"][0].as_f64().expect("x");
    let blind = of("centre");
    for c in &blind {
        assert_eq!(
            c["landing"], blind[0]["landing"],
            "the same state, the same strokes"
        );
    }
    let told = of("targets");
    let mean_x = |far: bool| {
        let near_or_far: Vec<f64> = told
            .iter()
            .filter(|c| (target_x(c) > 1.5) == far)
            .map(|c| landing_x(c))
            .collect();
        near_or_far.iter().sum::<f64>() / near_or_far.len() as f64
    };
    // 1.16 m for the targets at 1 m, 1.64 m for those at 2 m when written.
    assert!(
        mean_x(true) > mean_x(false) + 0.3,
        "near {} far {}",
        mean_x(false),
        mean_x(true)
    );
}

/// The portfolio's ESS column: the exponential's weights exp(−γR) leave a handful of a
/// batch's episodes at γ = 10 (N·exp(−γ²Var[R]) for Gaussian R) and nearly all at
/// γ = 0.1; mean-variance, at the same γ, weighs every episode.
#[test]
fn the_exponential_gradient_rests_on_fewer_episodes_as_gamma_grows() {
    let run = |objective: &str| {
        json_lines(&[
            "exp",
            "portfolio",
            "--algo",
            "npg",
            "--objective",
            objective,
            "--gammas",
            "0.1,10",
            "--seeds",
            "1",
            "--iterations",
            "100",
            "--json",
            "--quiet",
        ])
    };
    let exponential = run("exponential");
    let ess = |rows: &[Value], gamma: f64| {
        let row = rows
            .iter()
            .find(|r| number(r, "gamma") == gamma)
            .expect("a run at γ");
        (number(row, "ess"), number(row, "var_R"))
    };
    let (low, _) = ess(&exponential, 0.1);
    let (high, variance) = ess(&exponential, 10.0);
    assert!(low > 800.0 && low <= 1000.0, "γ 0.1: {low}");
    // Var[R] ≈ 0.1 here (12 episodes of 1000 when written): 1000·exp(−100·0.1) is far
    // below one, and what is left is the worst few episodes.
    assert!(
        high < 50.0 && variance > 0.05,
        "γ 10: {high} (Var {variance})"
    );
    for row in run("mean-variance") {
        assert_eq!(number(&row, "ess"), 1000.0, "{row}");
    }
}

/// `rally exp returns`: the EKF's prediction errors cost the contact-aware prior, and
/// nothing at zero noise, where it returns as the fast task says it does.
#[test]
fn prediction_errors_cost_the_returns_and_none_without_noise() {
    let dir = tempfile::tempdir().unwrap();
    let config = rally_testkit::fixtures::learn_config(dir.path(), "model_states = 2000");
    let rows = json_lines(&[
        "exp",
        "returns",
        "--gammas",
        "0",
        "--noise",
        "0,0.01",
        "--iterations",
        "3",
        "--features",
        "256",
        "--tracks",
        "300",
        "--eval-balls",
        "300",
        "--config",
        &config,
        "--json",
        "--quiet",
    ]);
    assert_eq!(rows.len(), 4, "2 noise levels × (the prior, γ = 0)");
    let prior = |noise: f64| {
        rows.iter()
            .find(|r| r["policy"] == "prior" && number(r, "noise") == noise)
            .expect("a prior row")
    };
    let (exact, noisy) = (prior(0.0), prior(0.01));
    assert_eq!(number(exact, "prediction_commits"), 0.0);
    assert_eq!(number(exact, "prediction_position_rms_m"), 0.0);
    assert!(number(noisy, "prediction_commits") >= 150.0, "{noisy}");
    let rms = number(noisy, "prediction_position_rms_m");
    assert!(rms > 0.001 && rms < 0.1, "{noisy}");
    assert!(number(exact, "return_rate") >= 0.95, "{exact}");
    assert!(
        number(noisy, "mean_cost") > number(exact, "mean_cost"),
        "a predicted ball off the strings costs: {exact} against {noisy}"
    );
}

/// `sweep` (an experiment and its options) in `shards` shards: each shard's JSON lines
/// are the whole sweep's lines for its runs, every run is in exactly one shard, and
/// `rally exp merge` of the shards prints the whole sweep's JSON lines, in its order, and
/// its table — all digit for digit but for the fields in `timed` (wall times, the
/// table's last column).
fn shards_merge_into_the_whole(sweep: &str, shards: usize, runs: usize, timed: &[&str]) {
    let sweep: Vec<&str> = sweep.split_whitespace().collect();
    let sweep = &sweep[..];
    let run = |extra: &[&str]| stdout(&[&["exp"], sweep, extra].concat());
    let untimed = |lines: &str| -> Vec<String> {
        let untime = |line: &str| {
            let mut row: Value = serde_json::from_str(line).expect("a JSON line");
            timed.iter().for_each(|field| row[*field] = Value::Null);
            row.to_string()
        };
        lines.lines().map(untime).collect()
    };
    let sorted = |mut lines: Vec<String>| {
        lines.sort();
        lines
    };
    let whole = run(&["--json"]);
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    let mut sharded = String::new();
    for i in 1..=shards {
        let lines = run(&["--json", "--shard", &format!("{i}/{shards}")]);
        let file = dir.path().join(format!("shard{i}.jsonl"));
        std::fs::write(&file, &lines).unwrap();
        files.push(file.to_string_lossy().into_owned());
        sharded.push_str(&lines);
    }
    assert_eq!(whole.lines().count(), runs, "{whole}");
    assert_eq!(
        sorted(untimed(&sharded)),
        sorted(untimed(&whole)),
        "the shards' lines are the whole sweep's, each once"
    );
    let from = files.join(",");
    let merge =
        |extra: &[&str]| stdout(&[&["exp", "merge", "--from", &from], sweep, extra].concat());
    let merged = merge(&["--json"]);
    assert_eq!(
        untimed(&merged),
        untimed(&whole),
        "in the whole sweep's order"
    );
    if timed.is_empty() {
        assert_eq!(merged, whole, "byte for byte");
    }
    let untimed_table = |table: String| -> Vec<String> {
        let last_column_aside = |line: &str| match line.trim_end().rsplit_once(' ') {
            Some((rest, _)) if !timed.is_empty() => rest.trim_end().to_owned(),
            _ => line.to_owned(),
        };
        table.lines().map(last_column_aside).collect()
    };
    assert_eq!(untimed_table(merge(&[])), untimed_table(run(&[])));
}

/// The portfolio sweep in four shards merges digit for digit.
#[test]
fn a_sharded_sweep_merges_into_the_whole_sweeps_output() {
    let sweep = "portfolio --gammas 0.1,5 --seeds 3 --iterations 60 --samples 200 --quiet";
    shards_merge_into_the_whole(sweep, 4, 6, &[]);
}

/// The returns' sweep — per noise level the prior and each (γ, seed) run, through the
/// EKF's errors — in two shards merges digit for digit.
#[test]
fn the_returns_sweep_shards() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = format!(
        "returns --gammas 0,1 --noise 0,0.01 --iterations 1 --rollouts 20 --features 64 \
         --tracks 100 --eval-balls 50 --quiet --config {}",
        rally_testkit::fixtures::learn_config(dir.path(), "model_states = 500")
    );
    shards_merge_into_the_whole(&sweep, 2, 6, &[]);
}

/// The learners' sweep in two shards: the same runs, their wall times aside.
#[test]
fn the_meta_learning_sweep_shards() {
    let sweep = "meta-learning --algos crkr,creps --episodes 200 --rollouts 100 --seeds 2 \
                 --eval-every 100 --eval-balls 50 --quiet";
    shards_merge_into_the_whole(sweep, 2, 4, &["seconds"]);
}

/// deploy/sweep's Slurm array job and Kubernetes Indexed Job, each task run as its
/// scheduler would run it (the environment it sets, bash as the shell): every shard's
/// file is the sweep's `--shard I/N` output, under both schedulers' numbering.
#[test]
fn the_cluster_jobs_write_each_shard_of_the_sweep() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let sweep = [
        "--gammas",
        "0.1,5",
        "--seeds",
        "2",
        "--iterations",
        "40",
        "--samples",
        "200",
    ];
    let dir = tempfile::tempdir().unwrap();
    let task = |script: &str, env: &[(&str, String)], out: &Path, args: &[&str]| {
        let status = Command::new("bash")
            .arg(Path::new(root).join(script))
            .args(args)
            .current_dir(root)
            .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
            .env("SWEEP_DIR", out)
            .env("RALLY", rally_testkit::binary("rally"))
            .status()
            .expect("bash runs");
        assert!(status.success(), "{script} {env:?}");
    };
    let (slurm, kubernetes) = (dir.path().join("slurm"), dir.path().join("kubernetes"));
    for i in 1..=2 {
        task(
            "deploy/sweep/portfolio.sbatch",
            &[
                // An array --array=3-4: the shard is the task's place in it.
                ("SLURM_ARRAY_TASK_ID", (i + 2).to_string()),
                ("SLURM_ARRAY_TASK_MIN", "3".into()),
                ("SLURM_ARRAY_TASK_COUNT", "2".into()),
                ("SLURM_SUBMIT_DIR", root.into()),
            ],
            &slurm,
            &sweep,
        );
        let mut args = vec!["portfolio"];
        args.extend(sweep);
        task(
            "deploy/sweep/run-shard.sh",
            &[
                ("JOB_COMPLETION_INDEX", (i - 1).to_string()),
                ("SHARDS", "2".into()),
            ],
            &kubernetes,
            &args,
        );
    }
    for i in 1..=2 {
        let expected = stdout(
            &[
                &["exp", "portfolio"],
                &sweep[..],
                &["--json", "--quiet", "--shard", &format!("{i}/2")],
            ]
            .concat(),
        );
        for folder in [&slurm, &kubernetes] {
            let file = folder.join(format!("shard-{i}-of-2.jsonl"));
            let written = std::fs::read_to_string(&file).expect("the shard's file");
            assert_eq!(written, expected, "{}", file.display());
        }
    }
}
