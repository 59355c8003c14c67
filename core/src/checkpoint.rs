//! Checkpoints: one safetensors file with every group's actor weights and the critic's
//! (PyTorch names, prefixed `actors.<group>.` / `critic.`), the optimizers' moments
//! (`adam.actors.<group>.*`, `adam.critic.*`), and a JSON header entry `macrpo` with the
//! iteration, RNG state, optimizer step counts, the agent groups and their networks' shapes (so
//! that a checkpoint alone rebuilds the learner), the curriculum position and the resolved
//! scenario. Formats 1 and 2 (one shared actor, `actor.*` and `adam.actor.*`) are still read. Written to a temporary file, synced, then renamed: a killed run
//! leaves either the old checkpoint or the new one, never a torn file.

use crate::config::AlgorithmConfig;
use crate::groups::{GroupPlan, GroupSpec};
use crate::policy::ActionHead;
use crate::ppo::Learner;
use crate::{CoreError, Result};
use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Format version written into every checkpoint. Format 4 stores [`CheckpointMeta::records`]
/// as raw bytes, one `U8` tensor `records/<file name>` each, where format 3 kept them as
/// strings in the JSON metadata: the records grow with the run (4.3 MB after 6,000 navigation
/// iterations), and escaping and parsing them twice per checkpoint took longer than the
/// rest of writing and reading it back. Format 3 names the actors by group; format 2 (one shared
/// actor) is read as one group; format 1 (before the networks' shapes and the typed curriculum
/// state) is still read: it resumes, but cannot be evaluated on its own.
pub const FORMAT_VERSION: u32 = 4;

/// Name prefix of the tensors that hold [`CheckpointMeta::records`] (format 4).
const RECORDS_PREFIX: &str = "records/";

/// Everything a checkpoint holds besides tensors.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckpointMeta {
    /// [`FORMAT_VERSION`] of the writer.
    pub format: u32,
    /// Completed iterations.
    pub iteration: usize,
    /// Env steps (per env, summed over envs) collected so far.
    pub env_steps: u64,
    /// The run's RNG after the last completed iteration.
    pub rng: ChaCha8Rng,
    /// Adam steps of the first group's actor optimizer (each group's: [`GroupMeta::adam_step`]).
    pub actor_adam_step: u64,
    /// Adam steps of the critic's optimizer.
    pub critic_adam_step: u64,
    /// The resolved scenario (TOML) the run was started with.
    pub scenario: String,
    /// The agent groups and the shape of their networks. Empty in format 1.
    #[serde(default)]
    pub groups: Vec<GroupMeta>,
    /// Where the run is in its scenario's curriculum.
    #[serde(default)]
    pub curriculum: CurriculumState,
    /// Text files the driver of the run keeps in step with its checkpoints, by file name, as
    /// they were after this iteration (the CLI: `metrics.csv` and `eval_metrics.csv`, so that
    /// a resume can tell a damaged one and rewrite it). Empty before it was stored.
    #[serde(default)]
    pub records: std::collections::BTreeMap<String, String>,
    /// The running moments of the discounted returns that `algorithm.reward_scale =
    /// "return-std"` divides the rewards by; `None` without reward scaling (or before it was
    /// stored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_moments: Option<crate::reward_scale::RunningMoments>,
}

/// A group of agents sharing one actor, and what its networks read and write.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GroupMeta {
    /// The group's name (`shared`: all agents of an env that declares no groups).
    pub name: String,
    /// The env's agents in the group, in slot order.
    pub agents: Vec<String>,
    /// Their slots in the env (format 2: `0..agents.len()`, it had one group).
    #[serde(default)]
    pub slots: Vec<usize>,
    /// Observation width (numbers per agent observation).
    pub observation_width: usize,
    /// The actor's head.
    pub head: ActionHead,
    /// The actor's hidden width (0 in format 2: the scenario's `algorithm.actor_hidden`).
    #[serde(default)]
    pub hidden: usize,
    /// Adam steps of the group's actor optimizer (format 2: `actor_adam_step`).
    #[serde(default)]
    pub adam_step: u64,
}

impl GroupMeta {
    /// The one group of an env whose agents all share the actor (what format 2 stored).
    pub fn for_spec(spec: &macrpo_env::EnvSpec) -> Result<Self> {
        Ok(GroupMeta {
            name: "shared".into(),
            agents: spec.agents.clone(),
            slots: (0..spec.num_agents()).collect(),
            observation_width: spec.shared_observation_width()?,
            head: ActionHead::for_space(spec.shared_action_space()?)?,
            hidden: 0,
            adam_step: 0,
        })
    }

    /// The groups of a learner, as a checkpoint stores them (`agents`: the env's agent names).
    pub fn of_learner(learner: &Learner, agents: &[String]) -> Vec<Self> {
        learner
            .plan
            .groups
            .iter()
            .zip(&learner.actors)
            .map(|(g, a)| GroupMeta {
                name: g.name.clone(),
                agents: g.agents.iter().map(|k| agents.get(*k).cloned().unwrap_or_default()).collect(),
                slots: g.agents.clone(),
                observation_width: g.obs_dim,
                head: g.head,
                hidden: g.hidden,
                adam_step: a.opt.step,
            })
            .collect()
    }
}

/// The plan of stored groups under `algo` (per-group learning rates, and hidden widths where the
/// checkpoint predates storing them). Slot order: the stored slots, or for one group without
/// them, its agents in order.
pub fn plan_of(groups: &[GroupMeta], algo: &AlgorithmConfig) -> Result<GroupPlan> {
    let n: usize = groups.iter().map(|g| g.agents.len()).sum();
    let mut of_agent = vec![usize::MAX; n];
    let mut specs = Vec::with_capacity(groups.len());
    for (i, g) in groups.iter().enumerate() {
        let slots =
            if g.slots.is_empty() && groups.len() == 1 { (0..g.agents.len()).collect() } else { g.slots.clone() };
        if slots.len() != g.agents.len() || slots.iter().any(|k| *k >= n || of_agent[*k] != usize::MAX) {
            return Err(CoreError::Checkpoint(format!(
                "metadata `macrpo`, field `groups`: group `{}`: its agent slots {slots:?} do not fit",
                g.name
            )));
        }
        slots.iter().for_each(|k| of_agent[*k] = i);
        let actor = algo.groups.actor.get(&g.name).cloned().unwrap_or_default();
        specs.push(GroupSpec {
            name: g.name.clone(),
            agents: slots,
            obs_dim: g.observation_width,
            head: g.head,
            hidden: if g.hidden > 0 { g.hidden } else { actor.hidden.unwrap_or(algo.actor_hidden) },
            lr: actor.lr.unwrap_or(algo.actor_lr),
        });
    }
    if specs.is_empty() {
        return Err(CoreError::Checkpoint("metadata `macrpo`, field `groups`: no agent groups".into()));
    }
    Ok(GroupPlan { groups: specs, of_agent, roles: algo.groups.by != crate::groups::Grouping::PerAgent })
}

/// A run's position in its scenario's curriculum (stage 0 when it has none).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CurriculumState {
    /// Current stage (0 with no curriculum).
    pub stage: usize,
    /// Iteration the stage began at.
    pub since_iteration: usize,
    /// The promotion metric's values in the stage's evaluations, newest last.
    pub recent: Vec<f64>,
    /// How progress displays name the stage, e.g. `stage 2/3 comfort` (empty with none).
    pub label: String,
}

/// Format 1 kept the curriculum state as opaque JSON: `{"curriculum": {...}, "label": "..."}`.
#[derive(Deserialize)]
struct LegacyMeta {
    #[serde(default)]
    extra: Option<serde_json::Value>,
}

fn legacy_curriculum(json: &str) -> CurriculumState {
    let extra = serde_json::from_str::<LegacyMeta>(json).ok().and_then(|m| m.extra);
    let Some(extra) = extra else { return CurriculumState::default() };
    let mut state: CurriculumState =
        extra.get("curriculum").and_then(|c| serde_json::from_value(c.clone()).ok()).unwrap_or_default();
    state.label = extra.get("label").and_then(|l| l.as_str()).unwrap_or_default().to_string();
    state
}

/// The tensors of a learner's checkpoint: every net's weights (`actors.<group>.*`, `critic.*`,
/// PyTorch names) and every Adam's moments (`adam.actors.<group>.*`, `adam.critic.*`).
pub fn learner_tensors(l: &Learner) -> Result<Vec<(String, Tensor)>> {
    let mut tensors: Vec<(String, Tensor)> = Vec::new();
    for a in &l.actors {
        for p in a.opt.params() {
            tensors.push((format!("actors.{}.{}", a.name, p.name), p.var.as_tensor().clone()));
        }
    }
    for p in l.critic_opt.params() {
        tensors.push((format!("critic.{}", p.name), p.var.as_tensor().clone()));
    }
    for a in &l.actors {
        tensors.extend(a.opt.state(&format!("adam.actors.{}", a.name))?);
    }
    tensors.extend(l.critic_opt.state("adam.critic")?);
    Ok(tensors)
}

/// Sets `params` from the checkpoint's tensors `<prefix>.<name>`, each of the parameter's
/// shape (an error naming the tensor and both shapes otherwise).
pub fn load_params(loaded: &Loaded, prefix: &str, params: &[crate::nn::Param]) -> Result<()> {
    for p in params {
        let t = loaded.get(&format!("{prefix}.{}", p.name))?;
        if t.dims() != p.var.as_tensor().dims() {
            return Err(CoreError::Checkpoint(format!(
                "{}: tensor `{prefix}.{}` has shape {:?}, the network needs {:?}",
                loaded.path.display(),
                p.name,
                t.dims(),
                p.var.as_tensor().dims()
            )));
        }
        p.var.set(&t.to_dtype(p.var.dtype())?)?;
    }
    Ok(())
}

/// Sets a learner's weights and optimizer state from a checkpoint of the same networks.
pub fn restore_learner(learner: &mut Learner, loaded: &Loaded) -> Result<()> {
    let set = |prefix: &str, params: &[crate::nn::Param]| load_params(loaded, prefix, params);
    let get = |n: &str| loaded.get(n);
    let legacy = loaded.meta.format < 3;
    if legacy && learner.actors.len() != 1 {
        return Err(CoreError::Checkpoint(format!(
            "{}: metadata `macrpo`, field `format`: format {} holds one shared actor, the scenario trains {} groups",
            loaded.path.display(),
            loaded.meta.format,
            learner.actors.len()
        )));
    }
    if !legacy {
        let stored: Vec<(&str, &[usize], usize, ActionHead)> = loaded
            .meta
            .groups
            .iter()
            .map(|m| (m.name.as_str(), m.slots.as_slice(), m.observation_width, m.head))
            .collect();
        let now: Vec<(&str, &[usize], usize, ActionHead)> =
            learner.plan.groups.iter().map(|g| (g.name.as_str(), g.agents.as_slice(), g.obs_dim, g.head)).collect();
        if stored != now {
            return Err(CoreError::Checkpoint(format!(
                "{}: metadata `macrpo`, field `groups`: its agent groups {:?} are not the scenario's {:?} \
                 (name, agent slots, observation width, head)",
                loaded.path.display(),
                stored,
                now
            )));
        }
    }
    for a in learner.actors.iter_mut() {
        let (weights, adam) = if legacy {
            ("actor".to_string(), "adam.actor".to_string())
        } else {
            (format!("actors.{}", a.name), format!("adam.actors.{}", a.name))
        };
        set(&weights, a.opt.params())?;
        a.opt.load_state(&adam, &get).map_err(|e| naming_file(loaded, e))?;
        a.opt.step = match loaded.meta.groups.iter().find(|m| m.name == a.name) {
            Some(m) if !legacy => m.adam_step,
            _ => loaded.meta.actor_adam_step,
        };
    }
    set("critic", learner.critic_opt.params())?;
    learner.critic_opt.load_state("adam.critic", &get).map_err(|e| naming_file(loaded, e))?;
    learner.critic_opt.step = loaded.meta.critic_adam_step;
    Ok(())
}

/// `e` with the checkpoint's path in front, when it does not name it yet.
fn naming_file(loaded: &Loaded, e: CoreError) -> CoreError {
    match e {
        CoreError::Checkpoint(m) if !m.starts_with(&loaded.path.display().to_string()) => {
            CoreError::Checkpoint(format!("{}: {m}", loaded.path.display()))
        }
        e => e,
    }
}

/// The groups a checkpoint stores as a plan under `algo` (the checkpoint's scenario's
/// `[algorithm]`): `None` for format 1, which stored none (its shapes are the env's:
/// [`GroupMeta::for_spec`]).
pub fn stored_plan(loaded: &Loaded, algo: &AlgorithmConfig) -> Result<Option<GroupPlan>> {
    if loaded.meta.groups.is_empty() {
        return Ok(None);
    }
    match plan_of(&loaded.meta.groups, algo) {
        Ok(plan) => Ok(Some(plan)),
        Err(e) => Err(naming_file(loaded, e)),
    }
}

/// The learner of a checkpoint, its networks shaped by `plan` (see [`stored_plan`]) and `algo`,
/// running on `threads` learner threads (0: one per core). No env is needed.
pub fn load_learner(loaded: &Loaded, algo: &AlgorithmConfig, threads: usize, plan: &GroupPlan) -> Result<Learner> {
    // The seed does not matter: every weight is overwritten.
    let mut learner = Learner::new(algo, plan, 0, candle_core::DType::F32)?;
    learner.set_threads(threads)?;
    restore_learner(&mut learner, loaded)?;
    Ok(learner)
}

/// Tensors by name, as read from a checkpoint.
#[derive(Debug)]
pub struct Loaded {
    /// The metadata.
    pub meta: CheckpointMeta,
    tensors: HashMap<String, Tensor>,
    path: PathBuf,
}

impl Loaded {
    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The tensor `name`, or an error naming the file and the tensor.
    pub fn get(&self, name: &str) -> Result<Tensor> {
        self.tensors
            .get(name)
            .cloned()
            .ok_or_else(|| CoreError::Checkpoint(format!("{}: tensor `{name}` is missing", self.path.display())))
    }
}

/// Writes `tensors` and `meta` to `path` atomically; a tensor holding NaN or infinite numbers
/// is [`CoreError::NonFiniteWeights`] and nothing is written.
pub fn save(path: &Path, tensors: &[(String, Tensor)], meta: &CheckpointMeta) -> Result<()> {
    let io = |e: std::io::Error| CoreError::Checkpoint(format!("{}: {e}", path.display()));
    let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let v: Vec<f32> = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        if v.iter().any(|x| !x.is_finite()) {
            // A network that went non-finite is never saved (it would be refused on load).
            return Err(CoreError::NonFiniteWeights { tensor: name.clone(), iteration: meta.iteration });
        }
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        bytes.push((name.clone(), raw, t.dims().to_vec()));
    }
    // The records travel as tensors, borrowed as they are (no copy of the growing text).
    let records = meta.records.iter().map(|(file, text)| (format!("{RECORDS_PREFIX}{file}"), text.as_bytes()));
    let views = bytes
        .iter()
        .map(|(n, raw, shape)| (n.clone(), safetensors::Dtype::F32, shape.clone(), raw.as_slice()))
        .chain(records.map(|(n, text)| (n, safetensors::Dtype::U8, vec![text.len()], text)))
        .map(|(n, dtype, shape, raw)| safetensors::tensor::TensorView::new(dtype, shape, raw).map(|v| (n, v)))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| CoreError::Checkpoint(format!("{}: {e}", path.display())))?;
    // The metadata keeps the small fields only (every field named, so a new one is not missed).
    let header_meta = CheckpointMeta {
        format: meta.format,
        iteration: meta.iteration,
        env_steps: meta.env_steps,
        rng: meta.rng.clone(),
        actor_adam_step: meta.actor_adam_step,
        critic_adam_step: meta.critic_adam_step,
        scenario: meta.scenario.clone(),
        groups: meta.groups.clone(),
        curriculum: meta.curriculum.clone(),
        records: Default::default(),
        reward_moments: meta.reward_moments,
    };
    let json = serde_json::to_string(&header_meta).map_err(|e| CoreError::Checkpoint(e.to_string()))?;
    let header = HashMap::from([("macrpo".to_string(), json)]);
    let data = safetensors::serialize(views, Some(header))
        .map_err(|e| CoreError::Checkpoint(format!("{}: {e}", path.display())))?;
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    // Only the checkpoint's own directory is made, never the ones above it: a run directory
    // deleted under a training run stays deleted.
    if !dir.is_dir() {
        std::fs::create_dir(dir).map_err(io)?;
    }
    let tmp = path.with_extension("safetensors.tmp");
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&data).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Ok(d) = std::fs::File::open(dir) {
        // Persist the rename itself; failure to sync a directory is not fatal on every filesystem.
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads a checkpoint; every failure names the file.
pub fn load(path: &Path) -> Result<Loaded> {
    let err = |m: String| CoreError::Checkpoint(format!("{}: {m}", path.display()));
    let data = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    // Where a safetensors file's parts lie: an 8-byte header length, the JSON header, the data.
    let declared = data.get(..8).map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]));
    let header_at = match declared {
        Some(n) if n <= data.len() as u64 => format!("header (bytes 8..{})", 8 + n),
        Some(n) => format!("header length (bytes 0..8: {n}, the file has {} bytes)", data.len()),
        None => format!("header length (bytes 0..8: the file has {} bytes)", data.len()),
    };
    let (_, header) = safetensors::SafeTensors::read_metadata(&data)
        .map_err(|e| err(format!("{header_at}: not a safetensors checkpoint ({e})")))?;
    let json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("macrpo"))
        .ok_or_else(|| err(format!("{header_at}: no `macrpo` metadata: not a macrpo checkpoint")))?;
    let mut meta: CheckpointMeta =
        serde_json::from_str(json).map_err(|e| err(format!("metadata `macrpo` (JSON): {e}")))?;
    match meta.format {
        FORMAT_VERSION | 3 | 2 => {}
        1 => meta.curriculum = legacy_curriculum(json),
        other => {
            return Err(err(format!(
                "metadata `macrpo`, field `format`: {other} is not one this version reads (1 to {FORMAT_VERSION})"
            )));
        }
    }
    let st =
        safetensors::SafeTensors::deserialize(&data).map_err(|e| err(format!("{header_at}, tensor table: {e}")))?;
    let mut tensors = HashMap::new();
    for name in st.names() {
        let view = st.tensor(name).map_err(|e| err(format!("tensor `{name}`: {e}")))?;
        if let Some(file) = name.strip_prefix(RECORDS_PREFIX) {
            if view.dtype() != safetensors::Dtype::U8 {
                return Err(err(format!("tensor `{name}` (a record file's text) is not u8")));
            }
            let text = std::str::from_utf8(view.data())
                .map_err(|e| err(format!("tensor `{name}` (a record file's text) is not UTF-8: {e}")))?;
            meta.records.insert(file.to_string(), text.to_string());
            continue;
        }
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(err(format!("tensor `{name}` is not f32")));
        }
        let v: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(err(format!("tensor `{name}` holds non-finite numbers")));
        }
        tensors.insert(name.to_string(), Tensor::from_vec(v, view.shape(), &Device::Cpu)?);
    }
    Ok(Loaded { meta, tensors, path: path.to_path_buf() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn round_trip_and_corruption_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.safetensors");
        let t = Tensor::new(&[[1.0f32, 2.0], [3.0, 4.0]], &Device::Cpu).unwrap();
        let meta = CheckpointMeta {
            format: FORMAT_VERSION,
            iteration: 3,
            env_steps: 10,
            rng: ChaCha8Rng::seed_from_u64(5),
            actor_adam_step: 7,
            critic_adam_step: 7,
            scenario: "[run]".into(),
            groups: vec![GroupMeta {
                name: "shared".into(),
                agents: vec!["a".into()],
                slots: vec![0],
                observation_width: 2,
                head: ActionHead::Categorical { n: 2 },
                hidden: 4,
                adam_step: 7,
            }],
            curriculum: CurriculumState {
                stage: 2,
                since_iteration: 1,
                recent: vec![0.5],
                label: "stage 3/3 x".into(),
            },
            records: [
                ("metrics.csv".to_string(), "iteration\n1\n".to_string()),
                ("eval_metrics.csv".to_string(), String::new()),
                ("n\u{e4}me \"quoted\".csv".to_string(), "a,\"b\"\n\u{e9}\\\n".to_string()),
            ]
            .into(),
            reward_moments: Some(crate::reward_scale::RunningMoments { count: 4.0, mean: -2.5, m2: 3.0 }),
        };
        save(&p, &[("actor.w".into(), t.clone())], &meta).unwrap();
        let l = load(&p).unwrap();
        assert_eq!(l.meta, meta);
        // Format 4 keeps the records out of the JSON header, as raw bytes.
        let data = std::fs::read(&p).unwrap();
        let (_, header) = safetensors::SafeTensors::read_metadata(&data).unwrap();
        assert!(!header.metadata().as_ref().unwrap()["macrpo"].contains("iteration\\n1"));
        // Format 3 (the records in the JSON metadata) still reads.
        let v3 = CheckpointMeta { format: 3, ..meta.clone() };
        let raw: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0].iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2, 2], &raw).unwrap();
        let header = HashMap::from([("macrpo".to_string(), serde_json::to_string(&v3).unwrap())]);
        let old = dir.path().join("v3.safetensors");
        std::fs::write(&old, safetensors::serialize([("actor.w", view)], Some(header)).unwrap()).unwrap();
        assert_eq!(load(&old).unwrap().meta, v3);
        assert_eq!(l.get("actor.w").unwrap().to_vec2::<f32>().unwrap(), vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        assert!(l.get("nope").unwrap_err().to_string().contains("nope"));
        let data = std::fs::read(&p).unwrap();
        std::fs::write(&p, &data[..data.len() / 2]).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("c.safetensors"), "{e}");
        assert!(!dir.path().join("c.safetensors.tmp").exists());
    }
}
