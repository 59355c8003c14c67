//! highway-env scenarios (`kind = "highway"`): bad settings are errors naming the file, line
//! and field before any worker starts, and what only highway-env can tell names the field when
//! the env is made. The adapter's own tests (equality with highway-env run directly, a scripted
//! crash, an off-road vehicle, determinism, clipping, errors) are pytest's
//! (`tests/python/test_highway.py`); the conformance suite runs the kind in `tests/conformance.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo::scenario;
use std::path::Path;

const HEAD: &str = "name = \"t\"\n[env]\nkind = \"highway\"\n[env.highway]\n";

fn err(body: &str) -> scenario::ScenarioError {
    scenario::parse(Path::new("bad.toml"), &format!("{HEAD}{body}")).unwrap_err()
}

#[test]
fn bad_settings_name_the_file_line_and_field() {
    let cases = [
        ("vehicle = 3\n", 5, "env.highway.vehicle", "unknown field `vehicle`"),
        ("vehicles = 5\n", 5, "env.highway.vehicles", "must be 1 to 4"),
        ("action = \"steer\"\n", 5, "env.highway.action", "unknown variant `steer`"),
        (
            "[env.highway.config]\ncontrolled_vehicles = 4\n",
            6,
            "env.highway.config.controlled_vehicles",
            "set by `vehicles`",
        ),
        (
            "[env.highway.config.observation]\ntype = \"Kinematics\"\n",
            6,
            "env.highway.config.observation.type",
            "MultiAgentObservation",
        ),
        ("[env.highway.config]\nduration = -1\n", 6, "env.highway.config.duration", "must be a positive number"),
        (
            "[env.highway.config.observation.observation_config]\nvehicles_count = 0\n",
            6,
            "env.highway.config.observation.observation_config.vehicles_count",
            "at least 1",
        ),
        (
            "[env.highway.config.observation.observation_config]\nfeatures = []\n",
            6,
            "env.highway.config.observation.observation_config.features",
            "at least one feature",
        ),
    ];
    for (body, line, field, words) in cases {
        let e = err(body);
        let shown = e.to_string();
        assert!(shown.contains("bad.toml"), "{shown}");
        assert_eq!((e.line, e.field.as_str()), (line, field), "{body}: {shown}");
        assert!(e.message.contains(words), "{body}: {shown}");
    }
}

/// What only highway-env can tell, reported when the env is made (as `macrpo scenario check`
/// does), as a config error naming the field under `[env.highway]`, with no traceback.
#[test]
fn highway_env_errors_name_the_field() {
    for (body, field, words) in [
        ("env_id = \"intersection-v9\"\n", "`env.highway.env_id`", "not a highway-env env"),
        ("[env.highway.config]\nduraton = 13\n", "`env.highway.config.duraton`", "has no setting `duraton`"),
    ] {
        common::expect_load_error(&format!("{HEAD}{body}"), field, words);
    }
}

/// The shipped scenario trains an iteration through the workers, evaluates with its driving
/// metrics, and records: learning vehicles labelled, their reward terms on their topics.
#[test]
fn the_shipped_scenario_trains_evaluates_and_records() {
    let s = common::scenario_with(
        "highway-intersection.toml",
        &["run.envs=2", "run.steps_per_iteration=13", "run.eval_episodes=2", "run.iterations=1"],
    );
    let tmp = tempfile::tempdir().unwrap();
    let run = common::train_into(&s, &tmp.path().join("run"));
    let value = |metric: &str| common::eval_metric(&run, 1, metric);
    let (arrived, crashed) = (value("arrival_rate"), value("crash_rate"));
    assert!(
        (0.0..=1.0).contains(&arrived) && (0.0..=1.0).contains(&crashed) && arrived + crashed <= 1.0 + 1e-9,
        "arrival {arrived}, crash {crashed}"
    );

    let file = tmp.path().join("hw.mcap");
    let report = common::record_one(&run, &file);
    assert!(report.steps >= 1 && report.steps <= 20, "{} steps in a 20 s episode", report.steps);
    let messages = common::mcap_json(&file);
    let labels = common::scene_labels(&messages);
    let terms = messages
        .iter()
        .filter(|(topic, _)| topic.starts_with("/agents/vehicle_"))
        .filter(|(_, v)| v["reward_terms"].as_object().is_some_and(|t| t.contains_key("collision_reward")))
        .count();
    assert_eq!(labels.into_iter().collect::<Vec<_>>(), ["vehicle_0", "vehicle_1", "vehicle_2"]);
    assert!(terms > 0, "no reward terms on the agents' topics");
    common::python_script("check_recording.py", &[file.as_os_str()]);
}
