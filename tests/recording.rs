//! Recordings and learning-curve outputs: an MCAP recording read back with the Rust reader
//! (schemas, channels, counts, time order, and every scene pose equal to a replay of the env
//! with the recorded actions), with the Python `mcap` package and `foxglove-sdk`'s message
//! classes; the metrics MCAP beside the CSV; `plot` of two runs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use macrpo::run::{self, RunDir};
use macrpo_env::{MultiAgentEnv, Transition};
use macrpo_native::Navigation;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// A tiny trained run (2 iterations) in `dir`.
fn tiny_run(dir: &Path, extra: &[&str]) -> RunDir {
    let s = common::tiny(extra);
    let d = RunDir::create(&s, Some(dir)).unwrap();
    run::train(&d, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    d
}

fn record_run(d: &RunDir, episodes: usize, out: &Path) -> macrpo::record::RecordReport {
    let loaded = run::load_run(&d.path).unwrap();
    let env = loaded.env().unwrap();
    let opts = macrpo::record::RecordOptions { episodes, policy: macrpo_core::EvalPolicy::Deterministic, seed: 11 };
    macrpo::record::record(&loaded.learner, &loaded.scenario.algorithm, env, opts, out, &AtomicBool::new(false))
        .unwrap()
}

struct Message {
    topic: String,
    schema: String,
    log_time: u64,
    json: serde_json::Value,
}

fn read(path: &Path) -> Vec<Message> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            Message {
                topic: m.channel.topic.clone(),
                schema: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                log_time: m.log_time,
                json: serde_json::from_slice(&m.data).unwrap(),
            }
        })
        .collect()
}

#[test]
fn a_recording_reads_back_and_its_poses_are_the_envs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tiny_run(&tmp.path().join("run"), &[]);
    let file = tmp.path().join("rec.mcap");
    let episodes = 2;
    let report = record_run(&d, episodes, &file);
    assert_eq!(report.episodes, episodes);
    let msgs = read(&file);
    let (s, _) = d.scenario().unwrap();
    let nav = s.env.config::<macrpo_native::NavigationKind>().unwrap().clone();
    let n = nav.agents;
    let max_steps = nav.max_steps;
    assert_eq!(report.steps, episodes * max_steps);

    // Channels, schemas and counts: a scene per step plus each episode's final state, one
    // message per agent and step (navigation's agents act until the time limit).
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for m in &msgs {
        *counts.entry(m.topic.clone()).or_default() += 1;
        let want = if m.topic == "/scene" { "foxglove.SceneUpdate" } else { "macrpo.AgentStep" };
        assert_eq!(m.schema, want, "{}", m.topic);
    }
    assert_eq!(counts["/scene"], episodes * (max_steps + 1));
    for k in 0..n {
        assert_eq!(counts[&format!("/agents/agent_{k}")], episodes * max_steps);
    }
    assert_eq!(counts.len(), n + 1);

    // Simulated time: scene timestamps strictly increase; the message time equals the entity
    // timestamps.
    let scenes: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/scene").collect();
    assert!(scenes.windows(2).all(|w| w[0].log_time < w[1].log_time));
    for m in &scenes {
        let ts = &m.json["entities"][0]["timestamp"];
        let t = ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap();
        assert_eq!(t, m.log_time);
    }

    // Replay each episode with the recorded actions: every agent and landmark entity sits where
    // the env puts them.
    let actions: Vec<Vec<f32>> = (0..episodes * max_steps)
        .map(|step| {
            (0..n)
                .map(|k| {
                    let agent: Vec<&Message> =
                        msgs.iter().filter(|m| m.topic == format!("/agents/agent_{k}")).collect();
                    agent[step].json["action"][0].as_f64().unwrap() as f32
                })
                .collect()
        })
        .collect();
    let mut env = Navigation::new(nav.clone()).unwrap();
    let mut tr = Transition::default();
    let mut checked = 0;
    for e in 0..episodes {
        env.reset(Some(11 + e as u64), &mut tr).unwrap();
        for t in 0..=max_steps {
            let scene = &scenes[e * (max_steps + 1) + t].json;
            let st = env.state().clone();
            for (i, p) in st.pos.iter().enumerate() {
                let ent =
                    scene["entities"].as_array().unwrap().iter().find(|x| x["id"] == format!("agent_{i}")).unwrap();
                let pos = &ent["spheres"][0]["pose"]["position"];
                assert!((pos["x"].as_f64().unwrap() - p[0] as f64).abs() < 1e-6, "episode {e} step {t} agent {i}");
                assert!((pos["y"].as_f64().unwrap() - p[1] as f64).abs() < 1e-6);
                checked += 1;
            }
            for (i, l) in st.landmarks.iter().enumerate() {
                let ent =
                    scene["entities"].as_array().unwrap().iter().find(|x| x["id"] == format!("landmark_{i}")).unwrap();
                assert!((ent["spheres"][0]["pose"]["position"]["x"].as_f64().unwrap() - l[0] as f64).abs() < 1e-6);
            }
            if t < max_steps {
                env.step(&actions[e * max_steps + t], &mut tr).unwrap();
            }
        }
    }
    assert_eq!(checked, episodes * (max_steps + 1) * n);

    // Agent messages carry the reward as the sum of its terms, a finite value estimate and the
    // time limit as truncation.
    for m in msgs.iter().filter(|m| m.topic.starts_with("/agents/")) {
        let terms: f64 = m.json["reward_terms"].as_object().unwrap().values().map(|v| v.as_f64().unwrap()).sum();
        assert!((terms - m.json["reward"].as_f64().unwrap()).abs() < 1e-5);
        assert!(m.json["value"].as_f64().unwrap().is_finite());
        let last = m.json["step"].as_u64().unwrap() as usize + 1 == max_steps;
        assert_eq!(m.json["truncated"].as_bool().unwrap(), last);
        assert!(!m.json["terminated"].as_bool().unwrap());
    }

    // The Python `mcap` reader and foxglove-sdk's SceneUpdate classes accept the file.
    let stdout = common::python_script("check_recording.py", &[file.as_os_str()]);
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(summary["scenes"].as_u64().unwrap() as usize, counts["/scene"]);
    assert_eq!(summary["agent_messages"].as_u64().unwrap() as usize, n * episodes * max_steps);
    assert_eq!(summary["counts"]["/scene"].as_u64().unwrap() as usize, counts["/scene"]);
}

#[test]
fn an_agent_that_finishes_early_is_recorded_up_to_its_last_step_only() {
    // The straight car starts 0.76 m from the end of its route, so it reaches its goal in the
    // first step; the turning car drives on until the 3 s time limit.
    let s = common::scenario_with(
        "unprotected-left.toml",
        &["run.envs=1", "run.eval_episodes=1", "env.left_turn.timeout_s=3.0", "env.left_turn.car1_start_y=[4.9, 4.9]"],
    );
    let trainer = run::trainer_for(&s).unwrap();
    let env = s.env_factory().unwrap()(0).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("left.mcap");
    let opts = macrpo::record::RecordOptions { episodes: 1, policy: macrpo_core::EvalPolicy::Deterministic, seed: 4 };
    let rep =
        macrpo::record::record(&trainer.learner, &s.algorithm, env, opts, &file, &AtomicBool::new(false)).unwrap();
    let msgs = read(&file);
    let straight: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/agents/straight").collect();
    assert_eq!(straight.len(), 1, "nothing after its goal");
    assert!(straight[0].json["terminated"].as_bool().unwrap());
    assert!(straight[0].json["reward_terms"]["goal"].as_f64().unwrap() > 0.0);
    let turner: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/agents/left_turner").collect();
    assert_eq!(turner.len(), rep.steps);
    // The turning car ends by the time limit or by one of its terminations.
    let last = turner.last().unwrap();
    assert!(last.json["truncated"].as_bool().unwrap() || last.json["terminated"].as_bool().unwrap());
    assert!(turner[..turner.len() - 1].iter().all(|m| !m.json["truncated"].as_bool().unwrap()));
    // The scene keeps the finished car where it stopped.
    let scene = msgs.iter().rfind(|m| m.topic == "/scene").unwrap();
    assert!(scene.json["entities"].as_array().unwrap().iter().any(|e| e["id"] == "car_1"));
}

#[test]
fn training_writes_its_metrics_to_mcap_as_in_the_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tiny_run(&tmp.path().join("run"), &[]);
    let rows = run::read_metrics(&d.metrics_path()).unwrap();
    let msgs = read(&d.metrics_mcap_path());
    let evals: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/eval/score").collect();
    let evaluated: Vec<_> = rows.iter().filter(|r| r["eval_mean"].is_finite()).collect();
    assert_eq!(evals.len(), evaluated.len());
    assert!(!evals.is_empty());
    for (m, r) in evals.iter().zip(&evaluated) {
        assert_eq!(m.json["mean"].as_f64().unwrap(), r["eval_mean"]);
        assert_eq!(m.log_time, r["iteration"] as u64 * 1_000_000_000);
    }
    let actor: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/train/loss/actor").collect();
    assert_eq!(actor.len(), rows.len());
    assert_eq!(actor[0].json["value"].as_f64().unwrap(), rows[0]["actor_loss"]);
}

#[test]
fn env_evaluation_metrics_are_kept_in_csv_and_mcap() {
    // The left turn reports success, collision, ... per evaluation.
    let s = common::scenario_with(
        "unprotected-left.toml",
        &[
            "run.envs=2",
            "run.steps_per_iteration=40",
            "run.iterations=2",
            "run.eval_episodes=2",
            "env.left_turn.timeout_s=2.0",
            "algorithm.actor_hidden=8",
            "algorithm.critic_hidden=8",
            "algorithm.batch_windows=4",
            "algorithm.sequence_length=5",
            "algorithm.epochs=1",
        ],
    );
    let tmp = tempfile::tempdir().unwrap();
    let d = RunDir::create(&s, Some(&tmp.path().join("run"))).unwrap();
    run::train(&d, &AtomicBool::new(false), &mut |_, _| {}).unwrap();
    let evals = run::read_eval_metrics(&d.eval_metrics_path()).unwrap();
    let success: Vec<_> = evals.iter().filter(|e| e.1 == "success").collect();
    assert_eq!(success.iter().map(|e| e.0).collect::<Vec<_>>(), vec![1, 2]);
    assert!(success.iter().all(|e| (0.0..=1.0).contains(&e.2) && e.3 == 2));
    let msgs = read(&d.metrics_mcap_path());
    let topics: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/eval/success").collect();
    assert_eq!(topics.len(), 2);
    assert_eq!(topics[1].json["value"].as_f64().unwrap(), success[1].2);
    assert_eq!(topics[1].log_time, 2_000_000_000);
    assert!(msgs.iter().any(|m| m.topic == "/eval/collision"));
    // The same metrics over the training episodes (a 2 s timeout: every env ends at least two
    // of its 40-step rollout's episodes), in train_metrics.csv and on /train/episode/<name>.
    let trains = run::read_eval_metrics(&d.train_metrics_path()).unwrap();
    let success: Vec<_> = trains.iter().filter(|e| e.1 == "success").collect();
    assert_eq!(success.iter().map(|e| e.0).collect::<Vec<_>>(), vec![1, 2]);
    assert!(success.iter().all(|e| (0.0..=1.0).contains(&e.2) && e.3 >= 4), "{success:?}");
    let topics: Vec<&Message> = msgs.iter().filter(|m| m.topic == "/train/episode/success").collect();
    assert_eq!(topics.len(), 2);
    assert_eq!(topics[1].json["value"].as_f64().unwrap(), success[1].2);
}

fn fake_run(dir: &Path, offset: f64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let mut w = csv::Writer::from_path(dir.join("metrics.csv")).unwrap();
    w.write_record(run::METRIC_COLUMNS).unwrap();
    for it in 1..=20 {
        let row: Vec<String> = run::METRIC_COLUMNS
            .iter()
            .map(|c| match *c {
                "iteration" => it.to_string(),
                "env_steps" => (it * 5000).to_string(),
                "eval_mean" => (-200.0 + offset + 4.0 * it as f64).to_string(),
                "eval_std" => "10".to_string(),
                _ => "0".to_string(),
            })
            .collect();
        w.write_record(&row).unwrap();
    }
    w.flush().unwrap();
    dir.to_path_buf()
}

#[test]
fn plot_of_two_runs_is_an_image_of_the_asked_size_with_both_curves() {
    let tmp = tempfile::tempdir().unwrap();
    let runs = vec![fake_run(&tmp.path().join("a"), 0.0), fake_run(&tmp.path().join("b"), 40.0)];
    let png = tmp.path().join("curves.png");
    macrpo::plot::plot(&runs, &png, macrpo::plot::XAxis::Iterations, (640, 400)).unwrap();
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (640, 400));
    let not_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(not_white > 640 * 400 / 50, "only {not_white} drawn pixels");
    // Both runs' line colours (plotters' Palette99, entries 0 and 1) are drawn.
    use plotters::style::{Color, Palette, Palette99};
    for i in 0..2 {
        let (r, g, b) = Palette99::pick(i).to_rgba().rgb();
        assert!(img.pixels().any(|p| p.0 == [r, g, b]), "no pixel of run {i}'s colour");
    }
    let svg = tmp.path().join("curves.svg");
    macrpo::plot::plot(&runs, &svg, macrpo::plot::XAxis::EnvSteps, (640, 400)).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("<polyline"));
    // Legend labels are text elements holding the run directories' names.
    for label in ["a", "b"] {
        assert!(text.lines().any(|l| l.trim() == label), "no legend label `{label}` in the SVG");
    }
    let err =
        macrpo::plot::plot(&runs, &tmp.path().join("x.jpg"), macrpo::plot::XAxis::Iterations, (10, 10)).unwrap_err();
    assert!(err.to_string().contains(".png or .svg"), "{err}");
}

/// Two lanes: `lane_0`'s agent drives the whole episode (10 steps); in `lane_1` the life
/// `car-17` joins after step 2 and arrives at step 4, then `car-18` joins after step 6 and is
/// cut off with everyone at step 10.
struct Lanes {
    spec: macrpo_env::EnvSpec,
    t: usize,
    alive: [bool; 2],
}

impl Lanes {
    fn new() -> Self {
        Lanes {
            spec: macrpo_env::EnvSpec {
                name: "lanes".into(),
                agents: vec!["lane_0".into(), "lane_1".into()],
                observation_spaces: vec![macrpo_env::Space::uniform_box(2, -1.0, 20.0); 2],
                action_spaces: vec![macrpo_env::Space::Discrete { n: 3 }; 2],
                groups: Vec::new(),
                idle_steps: false,
            },
            t: 0,
            alive: [false; 2],
        }
    }
}

impl MultiAgentEnv for Lanes {
    fn spec(&self) -> &macrpo_env::EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: Option<u64>, out: &mut Transition) -> macrpo_env::Result<()> {
        self.t = 0;
        self.alive = [true, false];
        *out = Transition::with_agents(2);
        out.agents[0] = macrpo_env::AgentStep { active: true, obs: vec![0.0, 0.0], ..Default::default() };
        Ok(())
    }
    fn step(&mut self, _actions: &[f32], out: &mut Transition) -> macrpo_env::Result<()> {
        let was = self.alive;
        self.t += 1;
        let t = self.t;
        *out = Transition::with_agents(2);
        for (k, was_alive) in was.into_iter().enumerate() {
            let obs = vec![t as f32, k as f32];
            if was_alive {
                let arrived = k == 1 && t == 4;
                out.agents[k] = macrpo_env::AgentStep {
                    active: true,
                    obs,
                    reward: 1.0,
                    terminated: arrived,
                    truncated: !arrived && t == 10,
                    ..Default::default()
                };
                self.alive[k] = !arrived && t < 10;
            } else if k == 1 && (t == 2 || t == 6) {
                let life = if t == 2 { "car-17" } else { "car-18" };
                out.agents[k] = macrpo_env::AgentStep {
                    active: true,
                    obs,
                    joined: true,
                    life: Some(life.into()),
                    ..Default::default()
                };
                self.alive[k] = true;
            }
        }
        Ok(())
    }
    fn scene(&self) -> Option<macrpo_env::Scene> {
        let objects = (0..2)
            .filter(|k| self.alive[*k])
            .map(|k| macrpo_env::SceneObject {
                id: format!("lane_{k}"),
                shape: macrpo_env::Shape::Sphere { radius: 0.5 },
                position: [self.t as f64, k as f64, 0.0],
                yaw: 0.0,
                color: [1.0, 1.0, 1.0, 1.0],
                label: None,
            })
            .collect();
        Some(macrpo_env::Scene { time_s: self.t as f64 * 0.1, objects, reward_terms: Vec::new() })
    }
}

#[test]
fn each_life_that_joins_is_recorded_under_its_own_name() {
    let tmp = tempfile::tempdir().unwrap();
    let algo = macrpo_core::AlgorithmConfig { actor_hidden: 8, critic_hidden: 8, ..Default::default() };
    let env = Lanes::new();
    let plan = macrpo_core::groups::GroupPlan::resolve(env.spec(), &algo).unwrap();
    let learner = macrpo_core::ppo::Learner::new(&algo, &plan, 1, candle_core::DType::F32).unwrap();
    let file = tmp.path().join("lanes.mcap");
    let opts = macrpo::record::RecordOptions { episodes: 2, policy: macrpo_core::EvalPolicy::Stochastic, seed: 3 };
    let report = macrpo::record::record(&learner, &algo, Box::new(env), opts, &file, &AtomicBool::new(false)).unwrap();
    assert_eq!(report.episodes, 2);
    let msgs = read(&file);
    let steps_of = |topic: &str| -> Vec<(u64, String, String)> {
        msgs.iter()
            .filter(|m| m.topic == topic)
            .map(|m| {
                let j = &m.json;
                (j["step"].as_u64().unwrap(), j["agent"].as_str().unwrap().into(), j["slot"].as_str().unwrap().into())
            })
            .collect()
    };
    // car-17 acts at steps 2 and 3 of each episode, car-18 at steps 6 to 9, both in slot lane_1.
    let car17 = steps_of("/agents/car-17");
    assert_eq!(car17.iter().map(|s| s.0).collect::<Vec<_>>(), vec![2, 3, 2, 3]);
    assert!(car17.iter().all(|s| s.1 == "car-17" && s.2 == "lane_1"));
    let car18 = steps_of("/agents/car-18");
    assert_eq!(car18.iter().map(|s| s.0).collect::<Vec<_>>(), vec![6, 7, 8, 9, 6, 7, 8, 9]);
    assert!(car18.iter().all(|s| s.1 == "car-18" && s.2 == "lane_1"));
    // The slot's own topic has no step: no life of that name ever joined it.
    assert!(steps_of("/agents/lane_1").is_empty());
    assert_eq!(steps_of("/agents/lane_0").len(), 20);
    // Every step of a life that joined has a value estimate from the critic.
    assert!(msgs.iter().filter(|m| m.topic == "/agents/car-18").all(|m| m.json["value"].as_f64().is_some()));
}
