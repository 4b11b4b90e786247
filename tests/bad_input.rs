//! rallyd and rally-sim refuse at start what would fail later: files and configs that
//! passed the old start-up checks and panicked at the first commit or inside rapier.
//! Each exits 2 naming what is wrong; none panics.

use rally_testkit::corpus::path as corpus;
use rally_testkit::{Domain, workspace_root};

/// `program --config CONFIG`, run until it exits.
fn start(domain: &Domain, program: &str, config: &str) -> (Option<i32>, String) {
    domain.exit_of(program, &["--config", config])
}

fn assert_refused(domain: &Domain, program: &str, config: &str, said: &str) {
    let (status, stderr) = start(domain, program, config);
    assert_eq!(status, Some(2), "{program}: {stderr}");
    assert!(
        stderr.contains(said),
        "{program} said {stderr:?}, not {said:?}"
    );
}

#[test]
fn rallyd_refuses_files_and_values_that_would_fail_later() {
    let domain = Domain::new("rallyd_refuses");
    let policy =
        |file: &str| domain.rallyd_config(&format!("[files]\npolicy = {:?}\n", corpus(file)));
    assert_refused(
        &domain,
        "rallyd",
        &policy("policy-13-weight-columns-for-14-sigma.json"),
        "expected 140 numbers, got 130",
    );
    assert_refused(
        &domain,
        "rallyd",
        &policy("policy-projection-5-rows-for-10-phases.json"),
        "do not fit together",
    );
    assert_refused(
        &domain,
        "rallyd",
        &policy("policy-projection-1e308.json"),
        "feature 3 overflows",
    );
    // A ProMP with 135 of its 140 weights.
    let dir = tempfile::tempdir().unwrap();
    let mut model: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(workspace_root().join("config/promp.json")).unwrap(),
    )
    .unwrap();
    let mean: Vec<serde_json::Value> = model["mean"][0].as_array().unwrap()[..135].to_vec();
    model["mean"] = serde_json::json!([mean, 135, null]);
    let cut = dir.path().join("promp.json");
    std::fs::write(&cut, model.to_string()).unwrap();
    let config = dir.path().join("rallyd.toml");
    std::fs::write(
        &config,
        format!(
            "[files]\nurdf = {:?}\npromp = \"promp.json\"\n",
            workspace_root().join("config/wam7.urdf")
        ),
    )
    .unwrap();
    assert_refused(
        &domain,
        "rallyd",
        &config.to_string_lossy(),
        "mean = 135 weights",
    );
    for (keys, said) in [
        (
            "[hitting]\nhorizon = [0.6, inf]\n",
            "hitting.horizon = [0.6, inf]",
        ),
        ("[hitting]\nhorizon = [0.6, nan]\n", "hitting.horizon"),
        (
            "[control]\nperiod = 1e-12\n",
            "control.period = 1e-12: must be in [0.0005, 0.1] s",
        ),
        ("[control]\nperiod = 1e11\n", "control.period = 1e11"),
        (
            "[realtime]\nspin_us = 9223372036854775807\n",
            "realtime.spin_us = 9223372036854775807",
        ),
        ("[hitting]\nplane_x = nan\n", "hitting.plane_x = NaN"),
        (
            "[control]\nrest = [-1.0, 1.2, 1.3, 1.7, -1.8, -1.7, -0.5]\n",
            "control.rest[5] = -1.7 rad is outside",
        ),
    ] {
        assert_refused(&domain, "rallyd", &domain.rallyd_config(keys), said);
    }
}

#[test]
fn rally_sim_refuses_configs_rapier_would_choke_on() {
    let domain = Domain::new("sim_refuses");
    let dir = tempfile::tempdir().unwrap();
    for (i, (keys, said)) in [
        ("[physics]\ngravity = nan\n", "physics.gravity = NaN"),
        (
            "[arm]\nrest = [-1.0, 1.2, 1.3, 1.7, -1.8, -1.7, -0.5]\n",
            "arm.rest[5] = -1.7 rad is outside",
        ),
        (
            "[arm]\nstiffness = [-1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
            "arm.stiffness[0] = -1",
        ),
        (
            "[ball]\nfloor_restitution = 5.0\n",
            "ball.floor_restitution = 5",
        ),
        ("[ball]\ndrag = 1e300\n", "ball.drag = 1e300"),
        (
            "[arm]\ncommand_timeout = 1e300\n",
            "arm.command_timeout = 1e300",
        ),
        (
            "[launcher]\nflight_time = [0.0, 0.0]\n",
            "launcher.flight_time",
        ),
        (
            "[launcher]\ndistance = [3.6, 3.0]\n",
            "launcher.distance = [3.6, 3]",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let config = dir.path().join(format!("sim{i}.toml"));
        std::fs::write(&config, keys).unwrap();
        assert_refused(&domain, "rally-sim", &config.to_string_lossy(), said);
    }
}
