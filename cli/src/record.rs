//! `macrpo record`: plays evaluation episodes with a trained policy and writes them to an MCAP
//! file that opens in Foxglove: per step a `foxglove.SceneUpdate` of the env's top-down scene
//! (topic `/scene`) and per agent a `macrpo.AgentStep` (topic `/agents/<name>`: observation,
//! action, reward and its terms, the critic's value, done flags). Messages are JSON with JSON
//! schemas; chunks are zstd-compressed and closed after every episode, so a file cut short by a
//! crash stays readable up to its last chunk, and Ctrl-C finishes the file properly.
//!
//! Timestamps are simulated time: episode k starts one second after episode k - 1 ended.

use anyhow::{Context, Result, bail};
use macrpo_core::EvalPolicy;
use macrpo_core::config::AlgorithmConfig;
use macrpo_core::episode::{Choice, CriticStepper, Driver, Hooks, play};
use macrpo_core::inference::ActorRef;
use macrpo_core::ppo::Learner;
use macrpo_env::{MultiAgentEnv, Scene, SceneObject, Shape, Transition, VecEnv};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// JSON schema of the subset of `foxglove.SceneUpdate` this writer emits (field names and types
/// of Foxglove's message definition; `tests/recording.rs` checks the messages against the
/// classes of the `foxglove-sdk` package).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("schemas/foxglove.SceneUpdate.json");
/// JSON schema of a `macrpo.AgentStep` message.
pub const AGENT_STEP_SCHEMA: &str = include_str!("schemas/macrpo.AgentStep.json");

/// The MCAP writer of a recording.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    scene_channel: u16,
    agent_schema: u16,
    /// Per life name (an agent slot's name, or the name of a life that joined it), its channel.
    agent_channels: BTreeMap<String, u16>,
    sequence: u32,
    /// Ids of the objects of the last scene written.
    shown: BTreeSet<String>,
}

impl<W: Write + Seek> std::fmt::Debug for Recorder<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("sequence", &self.sequence).finish()
    }
}

fn ns(seconds: f64) -> u64 {
    (seconds.max(0.0) * 1e9).round() as u64
}

fn time_json(seconds: f64) -> Value {
    let t = ns(seconds);
    json!({ "sec": t / 1_000_000_000, "nsec": t % 1_000_000_000 })
}

fn vec3(v: [f64; 3]) -> Value {
    json!({ "x": v[0], "y": v[1], "z": v[2] })
}

fn pose(position: [f64; 3], yaw: f64) -> Value {
    json!({
        "position": vec3(position),
        "orientation": { "x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos() },
    })
}

fn color(c: [f64; 4]) -> Value {
    json!({ "r": c[0], "g": c[1], "b": c[2], "a": c[3] })
}

/// One scene object as a Foxglove `SceneEntity`.
pub fn entity_json(o: &SceneObject, time_s: f64) -> Value {
    let (mut cubes, mut spheres, mut lines, mut texts) = (vec![], vec![], vec![], vec![]);
    match &o.shape {
        Shape::Sphere { radius } => spheres.push(json!({
            "pose": pose(o.position, o.yaw),
            "size": vec3([2.0 * radius, 2.0 * radius, 2.0 * radius]),
            "color": color(o.color),
        })),
        Shape::Box { length, width, height } => cubes.push(json!({
            "pose": pose(o.position, o.yaw),
            "size": vec3([*length, *width, *height]),
            "color": color(o.color),
        })),
        Shape::Line { points, thickness, closed } => lines.push(json!({
            // LineType: 0 LINE_STRIP, 1 LINE_LOOP.
            "type": if *closed { 1 } else { 0 },
            "pose": pose(o.position, o.yaw),
            "thickness": thickness,
            "scale_invariant": false,
            "points": points.iter().map(|p| vec3(*p)).collect::<Vec<_>>(),
            "color": color(o.color),
            "colors": [],
            "indices": [],
        })),
    }
    if let Some(label) = &o.label {
        let [x, y, z] = o.position;
        texts.push(json!({
            "pose": pose([x, y, z + 0.1], 0.0),
            "billboard": true,
            "font_size": 14.0,
            "scale_invariant": true,
            "color": color([1.0, 1.0, 1.0, 1.0]),
            "text": label,
        }));
    }
    json!({
        "timestamp": time_json(time_s),
        "frame_id": "world",
        "id": o.id,
        "lifetime": time_json(0.0),
        "frame_locked": false,
        "metadata": [],
        "arrows": [],
        "cubes": cubes,
        "spheres": spheres,
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": texts,
        "models": [],
    })
}

/// A `foxglove.SceneUpdate` of `scene` at `time_s`; `clear` first deletes every entity
/// (episode start), `gone` the entities of these ids (objects of the last scene that this one
/// no longer has, e.g. vehicles that arrived).
pub fn scene_update_json(scene: &Scene, time_s: f64, clear: bool, gone: &[&str]) -> Value {
    let deletions: Vec<Value> = if clear {
        vec![json!({ "timestamp": time_json(time_s), "type": 1, "id": "" })]
    } else {
        gone.iter().map(|id| json!({ "timestamp": time_json(time_s), "type": 0, "id": id })).collect()
    };
    json!({
        "deletions": deletions,
        "entities": scene.objects.iter().map(|o| entity_json(o, time_s)).collect::<Vec<_>>(),
    })
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording with one agent channel per name (a life that joins later with a
    /// name of its own gets its channel when it first acts).
    pub fn new(out: W, agents: &[String]) -> Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(512 * 1024))
            .library(format!("macrpo {}", env!("CARGO_PKG_VERSION")));
        let mut writer = options.create(out).context("starting the MCAP file")?;
        let scene_schema = writer.add_schema("foxglove.SceneUpdate", "jsonschema", SCENE_UPDATE_SCHEMA.as_bytes())?;
        let agent_schema = writer.add_schema("macrpo.AgentStep", "jsonschema", AGENT_STEP_SCHEMA.as_bytes())?;
        let scene_channel = writer.add_channel(scene_schema, "/scene", "json", &BTreeMap::new())?;
        let mut agent_channels = BTreeMap::new();
        for a in agents {
            let ch = writer.add_channel(agent_schema, &format!("/agents/{a}"), "json", &BTreeMap::new())?;
            agent_channels.insert(a.clone(), ch);
        }
        Ok(Recorder { writer, scene_channel, agent_schema, agent_channels, sequence: 0, shown: BTreeSet::new() })
    }

    fn write(&mut self, channel: u16, time_s: f64, message: &Value) -> Result<()> {
        let data = serde_json::to_vec(message)?;
        self.sequence += 1;
        let t = ns(time_s);
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: self.sequence, log_time: t, publish_time: t };
        self.writer.write_to_known_channel(&header, &data)?;
        Ok(())
    }

    /// Writes a scene update; objects of the previous scene that this one lacks are deleted.
    pub fn scene(&mut self, scene: &Scene, time_s: f64, clear: bool) -> Result<()> {
        let ids: BTreeSet<String> = scene.objects.iter().map(|o| o.id.clone()).collect();
        let gone: Vec<&str> = self.shown.difference(&ids).map(String::as_str).collect();
        let update = scene_update_json(scene, time_s, clear, &gone);
        self.shown = ids;
        self.write(self.scene_channel, time_s, &update)
    }

    /// Writes a step of the life `name` (topic `/agents/<name>`).
    pub fn agent(&mut self, name: &str, time_s: f64, message: &Value) -> Result<()> {
        let ch = match self.agent_channels.get(name) {
            Some(ch) => *ch,
            None => {
                let ch =
                    self.writer.add_channel(self.agent_schema, &format!("/agents/{name}"), "json", &BTreeMap::new())?;
                self.agent_channels.insert(name.to_string(), ch);
                ch
            }
        };
        self.write(ch, time_s, message)
    }

    /// Closes the current chunk and flushes it to the file (what a crash keeps).
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish()?;
        Ok(())
    }
}

/// What `record` did.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordReport {
    /// Episodes fully recorded.
    pub episodes: usize,
    /// Env steps recorded.
    pub steps: usize,
    /// Per-episode summed reward of all agents.
    pub scores: Vec<f64>,
    /// Stopped early by `stop`.
    pub interrupted: bool,
}

/// What to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordOptions {
    /// Episodes to play.
    pub episodes: usize,
    /// How the actions are chosen (sampled, the argmax / mean, or the expected clipped action).
    pub policy: EvalPolicy,
    /// Episode e is reset with seed `seed + e`.
    pub seed: u64,
}

/// Plays episodes of `env` with `learner` (trained with `algo`), writing them to `out`; stops
/// early, finishing the file, when `stop` is raised. The actor, and the critic for each agent's
/// value estimate, run as in evaluation (the core's episode loop and critic stepper).
pub fn record(
    learner: &Learner,
    algo: &AlgorithmConfig,
    mut env: Box<dyn MultiAgentEnv>,
    opts: RecordOptions,
    out: &Path,
    stop: &AtomicBool,
) -> Result<RecordReport> {
    let RecordOptions { policy, seed, .. } = opts;
    let spec = env.spec().clone();
    let n = spec.num_agents();
    // Some envs (Python ones) have a scene only once an episode has started.
    let mut probe = Transition::default();
    env.reset(Some(seed), &mut probe)?;
    if env.scene().is_none() {
        bail!("env `{}` cannot describe its scene, so there is nothing to record", spec.name);
    }
    let file = File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut envs = VecEnv::new(vec![env])?;
    envs.set_auto_reset(false);
    let actor = ActorRef::of(learner)?;
    let mut driver = Driver::new(&actor, 1)?;
    let critic = CriticStepper::new(&learner.critic, learner.kernels, algo, &learner.layout, (1, n))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x007e_c07d);
    let mut hooks = Scribe {
        rec: Recorder::new(BufWriter::new(file), &spec.agents)?,
        critic,
        agents: spec.agents.clone(),
        stop,
        episode: 0,
        t: 0,
        offset: 0.0,
        now: 0.0,
        score: 0.0,
        steps: 0,
        values: vec![f64::NAN; n],
        interrupted: false,
        failed: None,
        last_scene: None,
    };
    let choice = match policy {
        EvalPolicy::Stochastic => Choice::Sample,
        EvalPolicy::Deterministic => Choice::Mode,
        EvalPolicy::Expected => Choice::Expected,
        EvalPolicy::Random => Choice::Random,
    };
    let mut report = RecordReport { episodes: 0, steps: 0, scores: Vec::new(), interrupted: false };
    let result = record_episodes(&mut envs, &mut driver, &mut hooks, choice, &mut rng, opts, out, &mut report)
        .and_then(|()| hooks.rec.finish());
    result.map_err(|e| {
        e.context(format!(
            "the recording {} stops after {} whole episodes; `macrpo recover {}` writes what it holds into a file \
             every MCAP reader opens",
            out.display(),
            report.episodes,
            out.display()
        ))
    })?;
    Ok(report)
}

/// The bytes above which `record` warns, from the first episode's size, before it goes on.
const LARGE_RECORDING_BYTES: f64 = 1024.0 * 1024.0 * 1024.0;

/// `record`'s episode loop (the file already started; `finish` is the caller's).
#[allow(clippy::too_many_arguments)]
fn record_episodes<W: Write + Seek>(
    envs: &mut VecEnv,
    driver: &mut Driver<'_>,
    hooks: &mut Scribe<'_, W>,
    choice: Choice,
    rng: &mut ChaCha8Rng,
    opts: RecordOptions,
    out: &Path,
    report: &mut RecordReport,
) -> Result<()> {
    let RecordOptions { episodes, seed, .. } = opts;
    let stop = hooks.stop;
    for episode in 0..episodes {
        if stop.load(Ordering::SeqCst) {
            report.interrupted = true;
            break;
        }
        envs.reset_all(&[seed.wrapping_add(episode as u64)])?;
        driver.begin_episodes();
        hooks.episode = episode;
        hooks.t = 0;
        hooks.score = 0.0;
        let start = envs.scene(0).context("the env stopped describing its scene")?;
        hooks.now = hooks.offset + start.time_s;
        hooks.rec.scene(&start, hooks.now, true)?;
        play(envs, driver, choice, rng, hooks)?;
        if let Some(e) = hooks.failed.take() {
            return Err(e.context(format!("recording episode {episode} to {}", out.display())));
        }
        report.steps = hooks.steps;
        if hooks.interrupted {
            report.interrupted = true;
            break;
        }
        // The episode's final state, as the last step left it.
        let scene = hooks.last_scene.take().context("the env stopped describing its scene")?;
        hooks.rec.scene(&scene, hooks.offset + scene.time_s, false)?;
        hooks.offset += scene.time_s + 1.0;
        report.episodes += 1;
        report.scores.push(hooks.score);
        hooks.rec.flush()?;
        if episode == 0 && episodes > 1 {
            let first = std::fs::metadata(out).map_or(0.0, |m| m.len() as f64);
            let estimate = first * episodes as f64;
            if estimate > LARGE_RECORDING_BYTES {
                eprintln!(
                    "warning: {} episodes will take about {:.1} GB in {} (the first took {:.0} kB); Ctrl-C stops \
                     the recording and keeps it whole",
                    episodes,
                    estimate / 1e9,
                    out.display(),
                    first / 1e3
                );
            }
        }
    }
    Ok(())
}

/// Recording's bookkeeping around the episode loop: the scene before every step, the critic's
/// values, and one `macrpo.AgentStep` per active agent after it.
struct Scribe<'a, W: Write + Seek> {
    rec: Recorder<W>,
    critic: CriticStepper<'a>,
    agents: Vec<String>,
    stop: &'a AtomicBool,
    episode: usize,
    /// Step in the episode.
    t: usize,
    /// Simulated time at which this episode starts in the file.
    offset: f64,
    /// Simulated time of the step being played.
    now: f64,
    score: f64,
    steps: usize,
    values: Vec<f64>,
    interrupted: bool,
    /// Why writing the last step failed.
    failed: Option<anyhow::Error>,
    /// The scene after the last step.
    last_scene: Option<Scene>,
}

impl<W: Write + Seek> Hooks for Scribe<'_, W> {
    fn acted(&mut self, driver: &Driver<'_>) -> macrpo_core::Result<()> {
        self.critic.values(driver, &mut self.values)
    }

    fn stepped(&mut self, driver: &Driver<'_>, envs: &VecEnv) -> macrpo_core::Result<bool> {
        // A failure to write stops the episode loop; `record` reports it.
        match self.write_step(driver, envs) {
            Ok(go_on) => Ok(go_on),
            Err(e) => {
                self.failed = Some(e);
                Ok(false)
            }
        }
    }
}

impl<W: Write + Seek> Scribe<'_, W> {
    fn write_step(&mut self, driver: &Driver<'_>, envs: &VecEnv) -> Result<bool> {
        let slot = &envs.slots()[0];
        let after = envs.scene(0).context("the env stopped describing its scene")?;
        self.steps += 1;
        for (k, a) in slot.last.agents.iter().enumerate().filter(|(k, _)| driver.active(*k)) {
            self.score += a.reward as f64;
            let terms: serde_json::Map<String, Value> = after
                .reward_terms
                .get(k)
                .map(|t| t.iter().map(|(n, v)| (n.clone(), json!(v))).collect())
                .unwrap_or_default();
            let message = json!({
                "episode": self.episode,
                "step": self.t,
                "time": time_json(self.now),
                "agent": slot.lives[k],
                "slot": self.agents[k],
                "observation": driver.obs(k),
                "action": driver.action(k),
                "reward": a.reward,
                "reward_terms": terms,
                "value": self.values[k],
                "terminated": a.terminated,
                "truncated": a.truncated,
            });
            self.rec.agent(&slot.lives[k], self.now, &message)?;
        }
        self.t += 1;
        if envs.spec().episode_over(&slot.last) {
            self.last_scene = Some(after);
            return Ok(false);
        }
        if self.stop.load(Ordering::SeqCst) {
            self.interrupted = true;
            return Ok(false);
        }
        self.now = self.offset + after.time_s;
        self.rec.scene(&after, self.now, false)?;
        Ok(true)
    }
}

/// Topics of `metrics.mcap`: (topic, CSV column).
pub const METRIC_TOPICS: [(&str, &str); 13] = [
    ("/train/score", "train_score"),
    ("/train/loss/actor", "actor_loss"),
    ("/train/loss/critic", "critic_loss"),
    ("/train/entropy", "entropy"),
    ("/train/approx_kl", "approx_kl"),
    ("/train/clip_fraction", "clip_fraction"),
    ("/train/grad_norm/actor", "actor_grad_norm"),
    ("/train/grad_norm/critic", "critic_grad_norm"),
    ("/train/explained_variance", "explained_variance"),
    ("/train/lr/actor", "actor_lr"),
    ("/train/lr/critic", "critic_lr"),
    ("/time/rollout_s", "rollout_s"),
    ("/time/update_s", "update_s"),
];

const METRIC_SCHEMA: &str = r#"{"title":"macrpo.Metric","type":"object","properties":{"iteration":{"type":"integer"},"env_steps":{"type":"integer"},"value":{"type":"number"}}}"#;
const EVAL_SCHEMA: &str = r#"{"title":"macrpo.Evaluation","type":"object","properties":{"iteration":{"type":"integer"},"env_steps":{"type":"integer"},"episodes":{"type":"integer"},"mean":{"type":"number"},"std":{"type":"number"},"min":{"type":"number"},"max":{"type":"number"}}}"#;

/// The training metrics (rows of `metrics.csv`) as an MCAP file: one topic per metric
/// ([`METRIC_TOPICS`]), `/eval/score` with the evaluation's mean, std, min and max, and
/// `/eval/<name>` for each env evaluation metric (rows of `eval_metrics.csv`: iteration, name,
/// mean, episodes), and `/train/episode/<name>` for the same metrics over the training
/// episodes (rows of `train_metrics.csv`). A message's time is its iteration in seconds, so
/// Foxglove's plot x-axis counts iterations.
pub fn metrics_mcap(
    rows: &[BTreeMap<String, f64>],
    evals: &[(usize, String, f64, usize)],
    trains: &[(usize, String, f64, usize)],
) -> Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .library(format!("macrpo {}", env!("CARGO_PKG_VERSION")));
        let mut w = options.create(&mut buf)?;
        let metric = w.add_schema("macrpo.Metric", "jsonschema", METRIC_SCHEMA.as_bytes())?;
        let eval = w.add_schema("macrpo.Evaluation", "jsonschema", EVAL_SCHEMA.as_bytes())?;
        let eval_ch = w.add_channel(eval, "/eval/score", "json", &BTreeMap::new())?;
        let chans = METRIC_TOPICS
            .iter()
            .map(|(topic, _)| w.add_channel(metric, topic, "json", &BTreeMap::new()))
            .collect::<mcap::McapResult<Vec<_>>>()?;
        let mut seq = 0u32;
        let get = |row: &BTreeMap<String, f64>, k: &str| row.get(k).copied().unwrap_or(f64::NAN);
        for row in rows {
            let it = get(row, "iteration");
            let steps = get(row, "env_steps");
            let t = ns(it);
            let mut put = |ch: u16, msg: Value| -> Result<()> {
                seq += 1;
                let header =
                    mcap::records::MessageHeader { channel_id: ch, sequence: seq, log_time: t, publish_time: t };
                w.write_to_known_channel(&header, &serde_json::to_vec(&msg)?)?;
                Ok(())
            };
            if get(row, "eval_mean").is_finite() {
                put(
                    eval_ch,
                    json!({ "iteration": it as u64, "env_steps": steps as u64, "episodes": get(row, "eval_episodes") as u64,
                            "mean": get(row, "eval_mean"), "std": get(row, "eval_std"),
                            "min": get(row, "eval_min"), "max": get(row, "eval_max") }),
                )?;
            }
            for ((_, column), ch) in METRIC_TOPICS.iter().zip(&chans) {
                let v = get(row, column);
                if v.is_finite() {
                    put(*ch, json!({ "iteration": it as u64, "env_steps": steps as u64, "value": v }))?;
                }
            }
        }
        let mut env_channels: BTreeMap<String, u16> = BTreeMap::new();
        let long_rows = evals.iter().map(|r| ("/eval", r)).chain(trains.iter().map(|r| ("/train/episode", r)));
        for (prefix, (it, name, mean, episodes)) in long_rows {
            let topic = format!("{prefix}/{name}");
            let ch = match env_channels.get(&topic) {
                Some(ch) => *ch,
                None => {
                    let ch = w.add_channel(metric, &topic, "json", &BTreeMap::new())?;
                    env_channels.insert(topic, ch);
                    ch
                }
            };
            seq += 1;
            let t = ns(*it as f64);
            let header = mcap::records::MessageHeader { channel_id: ch, sequence: seq, log_time: t, publish_time: t };
            let value = if mean.is_finite() { json!(mean) } else { Value::Null };
            let msg = json!({ "iteration": it, "value": value, "episodes": episodes });
            w.write_to_known_channel(&header, &serde_json::to_vec(&msg)?)?;
        }
        w.finish()?;
    }
    Ok(buf.into_inner())
}
