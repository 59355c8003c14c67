//! SUMO scenarios (`kind = "sumo"`): bad files are errors naming the file, line, field and
//! what is wrong, before any simulator starts; what only SUMO can tell (edges, signal ids,
//! hooks) is reported by `macrpo scenario check`, which loads the network and routes with
//! SUMO itself. The adapter's own tests (signal constraints, masks, metrics against SUMO's
//! tripinfo and summary, flows, hooks, learning vehicles) are pytest's,
//! `tests/python/test_sumo_*.py`, run by `scripts/test.sh`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

mod common;
use macrpo::scenario::{self, ScenarioError};
use std::path::Path;

/// A valid SUMO scenario up to its signals table; tests append to it.
const HEAD: &str = r#"name = "t"
[env]
kind = "sumo"
[env.sumo.network]
netgenerate = ["--grid", "--grid.number=2", "--grid.attach-length=100", "--tls.set=A0,A1,B0,B1"]
[[env.sumo.demand.flows]]
id = "we"
from = "left0A0"
to = "B0right0"
vehicles_per_hour = 600
"#;

/// Lines of HEAD (the first appended line is HEAD_LINES + 1).
const HEAD_LINES: usize = 10;

fn err(body: &str) -> ScenarioError {
    scenario::parse(Path::new("bad.toml"), &format!("{HEAD}{body}")).unwrap_err()
}

/// The error names bad.toml, `line` (relative to the appended body: 1 is its first line),
/// `field`, and has `words` in its message.
fn expect(e: &ScenarioError, line: usize, field: &str, words: &str) {
    let shown = e.to_string();
    assert_eq!(e.file, Path::new("bad.toml"), "{shown}");
    assert_eq!(e.line, HEAD_LINES + line, "{shown}");
    assert_eq!(e.field, field, "{shown}");
    assert!(e.message.contains(words), "{shown}");
}

#[test]
fn the_head_alone_is_valid() {
    scenario::parse(Path::new("ok.toml"), HEAD).unwrap();
}

#[test]
fn unknown_field_in_a_nested_table() {
    expect(&err("[env.sumo.signals]\nmin_gren = 5\n"), 2, "env.sumo.signals.min_gren", "unknown field `min_gren`");
}

#[test]
fn unknown_observation_term() {
    let e = err("[env.sumo.signals]\nobservation = [\"phase\", \"queues\"]\n");
    expect(&e, 2, "env.sumo.signals.observation", "unknown variant `queues`");
    assert!(e.message.contains("waiting_time"), "the message lists the terms: {e}");
}

#[test]
fn unknown_reward_term() {
    expect(
        &err("[env.sumo.signals.reward]\ndiff_waiting = 1.0\n"),
        2,
        "env.sumo.signals.reward.diff_waiting",
        "unknown variant `diff_waiting`",
    );
}

#[test]
fn two_networks() {
    let text = HEAD.replace("[[env.sumo.demand", "sumocfg = \"x.sumocfg\"\n[[env.sumo.demand");
    let e = scenario::parse(Path::new("bad.toml"), &text).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (4, "env.sumo.network"), "{e}");
    assert!(e.message.contains("gives 2 networks (sumocfg, netgenerate)"), "{e}");
}

#[test]
fn nodes_without_edges() {
    let text = HEAD.replace(
        "netgenerate = [\"--grid\", \"--grid.number=2\", \"--grid.attach-length=100\", \"--tls.set=A0,A1,B0,B1\"]",
        "nodes = \"a.nod.xml\"",
    );
    let e = scenario::parse(Path::new("bad.toml"), &text).unwrap_err();
    assert_eq!(e.field, "env.sumo.network.edges", "{e}");
    assert!(e.message.contains("netconvert reads both"), "{e}");
}

#[test]
fn no_demand() {
    let text = &HEAD[..HEAD.find("[[env.sumo.demand.flows]]").unwrap()];
    let e = scenario::parse(Path::new("bad.toml"), text).unwrap_err();
    assert_eq!(e.field, "env.sumo.demand", "{e}");
    assert!(e.message.contains("has no traffic"), "{e}");
}

#[test]
fn flow_without_destination() {
    expect(
        &err("[[env.sumo.demand.flows]]\nid = \"x\"\nfrom = \"a\"\n"),
        1,
        "env.sumo.demand.flows[1].to",
        "is needed",
    );
}

#[test]
fn duplicate_flow_id() {
    let e = err("[[env.sumo.demand.flows]]\nid = \"we\"\nfrom = \"a\"\nto = \"b\"\nvehicles_per_hour = 10\n");
    expect(&e, 2, "env.sumo.demand.flows[1].id", "earlier flow");
}

#[test]
fn flow_rate_names_a_missing_parameter() {
    let e = err("[[env.sumo.demand.flows]]\nid = \"x\"\nfrom = \"a\"\nto = \"b\"\nvehicles_per_hour = \"rush\"\n");
    expect(&e, 5, "env.sumo.demand.flows[1].vehicles_per_hour", "parameter `rush`");
}

#[test]
fn parameter_with_a_backwards_range() {
    expect(
        &err("[env.sumo.parameters.demand]\nrange = [1.2, 0.8]\n"),
        2,
        "env.sumo.parameters.demand.range",
        "not [low, high]",
    );
}

#[test]
fn decision_interval_not_a_multiple_of_the_step() {
    let e = err(
        "[env.sumo.simulation]\nstep_length = 2.0\nhorizon = 1000.0\n[env.sumo.signals]\ndecision_interval = 5.0\n",
    );
    expect(&e, 5, "env.sumo.signals.decision_interval", "not a multiple of simulation.step_length");
}

#[test]
fn yellow_longer_than_a_decision() {
    let e = err("[env.sumo.signals]\ndecision_interval = 5.0\nyellow_time = 6.0\n");
    expect(&e, 2, "env.sumo.signals.decision_interval", "must exceed yellow_time");
}

#[test]
fn max_green_below_min_green_plus_a_decision() {
    expect(
        &err("[env.sumo.signals]\nmin_green = 10.0\nmax_green = 12.0\n"),
        3,
        "env.sumo.signals.max_green",
        "at least min_green + decision_interval (15 s)",
    );
}

#[test]
fn unknown_collision_action() {
    let e = err("[env.sumo.simulation]\ncollision_action = \"explode\"\n");
    expect(&e, 2, "env.sumo.simulation.collision_action", "unknown variant `explode`");
}

#[test]
fn bad_vehicle_settings_are_located() {
    let e = err("[env.sumo.vehicles]\nmax_agents = 4\nsafety = \"reckless\"\n");
    expect(&e, 3, "env.sumo.vehicles.safety", "unknown variant `reckless`");
    expect(&err("[env.sumo.vehicles]\nmax_agents = 4\nshare = 1.5\n"), 3, "env.sumo.vehicles.share", "(0, 1]");
    let e = err("[env.sumo.vehicles]\nmax_agents = 4\n[env.sumo.vehicles.reward]\nspeeding = 1.0\n");
    expect(&e, 4, "env.sumo.vehicles.reward.speeding", "unknown variant `speeding`");
    let e = err("[env.sumo.vehicles]\nmax_agents = 4\nlane_change = true\n");
    expect(&e, 3, "env.sumo.vehicles.lane_change", "needs action = \"discrete\"");
    let e = err("[env.sumo.vehicles]\nmax_agents = 4\naction_interval = 1.5\n");
    expect(&e, 3, "env.sumo.vehicles.action_interval", "not a multiple of simulation.step_length");
    let e = err("[env.sumo.vehicles]\nmax_agents = 4\nobservation = [\"speed\", \"speed\"]\n");
    expect(&e, 3, "env.sumo.vehicles.observation", "`speed` is listed twice");
}

#[test]
fn vehicle_settings_of_unknown_names_or_out_of_range() {
    let e = err("[env.sumo.vehicles]\nmax_agents = -1\n");
    expect(&e, 2, "env.sumo.vehicles.max_agents", "invalid value");
    let e = err("[env.sumo.vehicles]\nmax_agents = 1\naction = \"teleport\"\n");
    expect(&e, 3, "env.sumo.vehicles.action", "unknown variant `teleport`");
    let e = err("[env.sumo.vehicles]\nmax_agents = 1\nobservation = [\"colour\"]\n");
    expect(&e, 3, "env.sumo.vehicles.observation", "unknown variant `colour`");
    let e = err("[env.sumo.vehicles]\nmax_agents = 1\n[env.sumo.vehicles.select]\ntype = [\"cav\"]\n");
    expect(&e, 4, "env.sumo.vehicles.select.type", "unknown field `type`");
    let e = err("[env.sumo.vehicles]\nmax_agents = 1\nsafety = \"shield\"\nshield_gap = -1.0\n");
    expect(&e, 4, "env.sumo.vehicles.shield_gap", "must be >= 0 s");
    let e = err("[env.sumo.vehicles]\nmax_agents = 1\n[env.sumo.vehicles.reward]\nshield = 1.0\n");
    expect(&e, 4, "env.sumo.vehicles.reward.shield", "needs safety = \"shield\"");
}

#[test]
fn yellow_time_not_a_multiple_of_the_step() {
    let e = err(concat!(
        "[env.sumo.simulation]\nstep_length = 2.0\nhorizon = 1000.0\n",
        "[env.sumo.signals]\ndecision_interval = 10.0\nyellow_time = 3.0\n",
    ));
    expect(&e, 6, "env.sumo.signals.yellow_time", "not a multiple of simulation.step_length");
}

#[test]
fn signal_ids_while_signals_do_not_learn() {
    let e = err("[env.sumo.signals]\nlearn = false\nids = [\"A0\"]\n[env.sumo.vehicles]\nmax_agents = 2\n");
    expect(&e, 3, "env.sumo.signals.ids", "signals.learn is false");
}

#[test]
fn flow_with_an_empty_depart_lane() {
    let e = err(
        "[[env.sumo.demand.flows]]\nid = \"x\"\nfrom = \"a\"\nto = \"b\"\nvehicles_per_hour = 10\ndepart_lane = \"\"\n",
    );
    expect(&e, 6, "env.sumo.demand.flows[1].depart_lane", "is empty");
}

#[test]
fn no_learning_signals_and_no_vehicles_is_an_error() {
    expect(&err("[env.sumo.signals]\nlearn = false\n"), 2, "env.sumo.signals.learn", "the env would have no agents");
}

#[test]
fn hook_without_a_function() {
    expect(&err("[env.sumo.hooks]\nreward = \"hooks/r.py\"\n"), 2, "env.sumo.hooks.reward", "FILE.py:FUNCTION");
}

#[test]
fn missing_network_file_names_the_field() {
    let text = HEAD.replace(
        "netgenerate = [\"--grid\", \"--grid.number=2\", \"--grid.attach-length=100\", \"--tls.set=A0,A1,B0,B1\"]",
        "net_file = \"nowhere.net.xml\"",
    );
    let e = scenario::parse(Path::new("/tmp/bad.toml"), &text).unwrap_err();
    assert_eq!(e.field, "env.sumo.network.net_file", "{e}");
    assert!(e.message.contains("does not exist"), "{e}");
    assert_eq!(e.line, 5, "{e}");
}

#[test]
fn more_workers_than_one_per_simulation() {
    expect(&err("[env.sumo]\nworkers = 2\n"), 2, "env.sumo.workers", "libsumo allows one per process");
}

#[test]
fn a_resolved_sumo_scenario_reads_back_the_same() {
    let s = common::scenario_with("sumo-grid2x2.toml", &[]);
    let text = s.to_toml();
    assert!(text.contains("[env.sumo.signals.reward]") && text.contains("diff_waiting_time = 1.0"), "{text}");
    assert!(text.contains("scale = \"demand\""), "{text}");
    assert_eq!(scenario::parse(Path::new("again.toml"), &text).unwrap().to_toml(), text);
}

// ---- With SUMO: these start env workers (target/debug/macrpo-env-worker) on the venv. ----

/// What only SUMO can tell, reported when the env is made (as `macrpo scenario check` does),
/// as a config error naming the field under `[env.sumo]`.
#[test]
fn sumo_load_errors_name_the_field() {
    let cases = [
        (HEAD.replace("from = \"left0A0\"", "from = \"nowhere\""), "`env.sumo.demand.flows[0].from`", "nowhere"),
        (format!("{HEAD}[env.sumo.signals]\nids = [\"A0\", \"Z9\"]\n"), "`env.sumo.signals.ids", "Z9"),
        (
            format!(
                "{HEAD}[env.sumo.hooks]\nreward = \"{}:no_such_function\"\n",
                common::repo().join("tests/python/macrpo_config.py").display()
            ),
            "`env.sumo.hooks.reward`",
            "no_such_function",
        ),
    ];
    for (text, field, words) in cases {
        common::expect_load_error(&text, field, words);
    }
}

/// Each shipped SUMO scenario trains two short iterations, evaluates, and writes its traffic
/// metrics.
#[test]
fn each_shipped_sumo_scenario_trains_two_iterations() {
    for file in ["sumo-intersection.toml", "sumo-grid2x2.toml", "sumo-corridor.toml"] {
        let s = common::scenario_with(
            file,
            &[
                "env.sumo.simulation.warmup=30",
                "env.sumo.simulation.horizon=100",
                "run.envs=2",
                "run.steps_per_iteration=20",
                "run.eval_episodes=2",
                "run.eval_every=1",
                "run.iterations=2",
            ],
        );
        let tmp = tempfile::tempdir().unwrap();
        let run = common::train_into(&s, &tmp.path().join("run"));
        assert_eq!(common::metrics(&run).len(), 2, "{file}");
        let value = |metric: &str| common::eval_metric(&run, 2, metric);
        // Traffic flowed and was measured: vehicles arrived, every vehicle lost some time.
        assert!(value("arrived") > 0.0 && value("throughput_per_h") > 0.0, "{file}");
        assert!(value("mean_delay_s") > 0.0 && value("mean_travel_time_s") > 0.0, "{file}");
        assert!(value("mean_queue") >= 0.0 && value("reward_diff_waiting_time").is_finite(), "{file}");
    }
}

/// Each shipped scenario with learning vehicles trains two short iterations, evaluates and
/// writes the vehicle metrics; the sumo-driver baseline plays the same seeds with SUMO driving
/// the same vehicles.
#[test]
fn each_shipped_vehicle_scenario_trains_two_iterations() {
    for file in ["sumo-unsignalised.toml", "sumo-joint.toml"] {
        let s = common::scenario_with(
            file,
            &[
                "env.sumo.simulation.warmup=30",
                "env.sumo.simulation.horizon=120",
                "run.envs=2",
                "run.steps_per_iteration=60",
                "run.eval_episodes=2",
                "run.eval_every=1",
                "run.iterations=2",
            ],
        );
        let tmp = tempfile::tempdir().unwrap();
        let run = common::train_into(&s, &tmp.path().join("run"));
        let value = |metric: &str| common::eval_metric(&run, 2, metric);
        assert!(value("vehicle_lives") > 0.0 && value("arrived") > 0.0, "{file}");
        assert!(value("learning_time_loss_s") >= 0.0 && value("human_time_loss_s") > 0.0, "{file}");
        assert!(value("collisions_per_1000_vehicles") >= 0.0, "{file}");
        if file == "sumo-unsignalised.toml" {
            recording_shows_learning_vehicles(&run, tmp.path());
        }
        let metric = |r: &macrpo_core::EvalReport, m: &str| r.metrics.iter().find(|x| x.0 == m).unwrap().1;
        let sumo = macrpo::run::evaluate_baseline(&s, "sumo-driver", 2).unwrap();
        let again = macrpo::run::evaluate_baseline(&s, "sumo-driver", 2).unwrap();
        assert_eq!(sumo.metrics, again.metrics, "{file}: the baseline is deterministic");
        assert_eq!(metric(&sumo, "collisions"), 0.0, "{file}: SUMO's driver does not collide here");
        if file == "sumo-unsignalised.toml" {
            let e = macrpo::run::evaluate_baseline(&s, "fixed-time", 1).unwrap_err().to_string();
            assert!(e.contains("`fixed-time` does not apply to this scenario"), "{e}");
        }
        assert!(metric(&sumo, "vehicle_lives") > 0.0, "{file}");
    }
}

/// A recording of a run with learning vehicles: they are green and labelled with their slot,
/// the others blue or red; each learning vehicle's topic is named after its vehicle id and
/// carries its reward terms.
fn recording_shows_learning_vehicles(run: &Path, dir: &Path) {
    let file = dir.join("vehicles.mcap");
    let report = common::record_one(run, &file);
    assert_eq!(report.steps, 120, "120 s of 1 s actions");
    let messages = common::mcap_json(&file);
    let labels = common::scene_labels(&messages);
    let (mut green, mut other, mut topics, mut with_terms) = (0, 0, std::collections::BTreeSet::new(), 0);
    for (topic, v) in &messages {
        if topic == "/scene" {
            for e in v["entities"].as_array().unwrap() {
                for c in e["cubes"].as_array().into_iter().flatten() {
                    let (r, g) = (c["color"]["r"].as_f64().unwrap(), c["color"]["g"].as_f64().unwrap());
                    if g > 0.4 && r < 0.2 { green += 1 } else { other += 1 }
                }
            }
        } else if let Some(name) = topic.strip_prefix("/agents/") {
            topics.insert(name.to_string());
            with_terms += usize::from(v["reward_terms"].as_object().is_some_and(|t| t.contains_key("time_loss")));
        }
    }
    assert!(labels.iter().any(|l| l.starts_with("vehicle_")), "labels {labels:?}");
    assert!(green > 0 && other > green, "{green} green (learning) and {other} other vehicle boxes");
    assert!(topics.iter().all(|t| t.contains('.')), "topics named by vehicle ids (`flow.n`): {topics:?}");
    assert!(with_terms > 0, "no agent step carried its reward terms");
    common::python_script("check_recording.py", &[file.as_os_str()]);
}

/// `eval --baseline`: the network's programs and max-pressure on the evaluation seeds; the
/// same baseline twice gives the same numbers, and the two baselines differ.
#[test]
fn baselines_are_deterministic_and_differ() {
    let s = common::scenario_with(
        "sumo-grid2x2.toml",
        &["env.sumo.simulation.warmup=30", "env.sumo.simulation.horizon=200", "run.envs=2", "run.eval_episodes=2"],
    );
    let delay = |r: &macrpo_core::EvalReport| r.metrics.iter().find(|m| m.0 == "mean_delay_s").unwrap().1;
    let fixed = macrpo::run::evaluate_baseline(&s, "fixed-time", 2).unwrap();
    let again = macrpo::run::evaluate_baseline(&s, "fixed-time", 2).unwrap();
    let pressure = macrpo::run::evaluate_baseline(&s, "max-pressure", 2).unwrap();
    assert_eq!(fixed.metrics, again.metrics);
    assert_ne!(delay(&fixed), delay(&pressure));
    let e = macrpo::run::evaluate_baseline(&s, "webster", 2).unwrap_err().to_string();
    assert!(
        e.contains("`webster` is not a baseline of env kind `sumo` (it has: fixed-time, actuated, max-pressure, max-wave, sumo-driver)"),
        "{e}"
    );
    let nav = common::tiny(&[]);
    let e = macrpo::run::evaluate_baseline(&nav, "fixed-time", 2).unwrap_err().to_string();
    assert!(
        e.contains("`fixed-time` is not a baseline of env kind `navigation` (it has: planner, avoiding-planner)"),
        "{e}"
    );
    let left = common::scenario_with("unprotected-left.toml", &[]);
    let e = macrpo::run::evaluate_baseline(&left, "fixed-time", 2).unwrap_err().to_string();
    assert!(e.contains("env kind `left-turn` has no baseline controllers"), "{e}");
}

/// `macrpo record` of a SUMO run: lanes as lines, vehicles as boxes that appear and are deleted
/// when they leave, signals by colour; foxglove-sdk's SceneUpdate classes accept every scene.
#[test]
fn a_sumo_recording_shows_vehicles_coming_and_going() {
    let s = common::scenario_with(
        "sumo-grid2x2.toml",
        &[
            "env.sumo.simulation.warmup=30",
            "env.sumo.simulation.horizon=150",
            "run.envs=1",
            "run.steps_per_iteration=10",
            "run.eval_episodes=0",
            "run.iterations=1",
        ],
    );
    let tmp = tempfile::tempdir().unwrap();
    let run = common::train_into(&s, &tmp.path().join("run"));
    let file = tmp.path().join("grid.mcap");
    let report = common::record_one(&run, &file);
    assert_eq!(report.steps, 30, "150 s of 5 s decisions");
    let bytes = std::fs::read(&file).unwrap();
    let (mut cubes, mut lines, mut deleted) = (0, 0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/scene" {
            continue;
        }
        let update: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        for e in update["entities"].as_array().unwrap() {
            cubes += e["cubes"].as_array().unwrap().len();
            lines += e["lines"].as_array().unwrap().len();
        }
        deleted += update["deletions"].as_array().unwrap().iter().filter(|d| d["type"] == 0).count();
    }
    assert!(cubes > 100 && lines > 50, "vehicles {cubes}, lane lines {lines}");
    assert!(deleted > 0, "no vehicle left the scene in 150 s");
    common::python_script("check_recording.py", &[file.as_os_str()]);
}
