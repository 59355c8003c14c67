//! Checkpoints: one safetensors file with the actor's and critic's weights (PyTorch names,
//! prefixed `actor.` / `critic.`), both optimizers' moments (`adam.actor.*`, `adam.critic.*`),
//! and a JSON header entry `macrpo` with the iteration, RNG state, optimizer step counts and
//! the resolved scenario. Written to a temporary file, synced, then renamed: a killed run
//! leaves either the old checkpoint or the new one, never a torn file.

use crate::{CoreError, Result};
use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Format version written into every checkpoint.
pub const FORMAT_VERSION: u32 = 1;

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
    /// Adam steps of the actor's optimizer.
    pub actor_adam_step: u64,
    /// Adam steps of the critic's optimizer.
    pub critic_adam_step: u64,
    /// The resolved scenario (TOML) the run was started with.
    pub scenario: String,
    /// State the driver of the run keeps beside the networks (the CLI's curriculum stage);
    /// opaque to the core. Absent in older checkpoints.
    #[serde(default)]
    pub extra: Option<serde_json::Value>,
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
    /// The tensor `name`, or an error naming the file and the tensor.
    pub fn get(&self, name: &str) -> Result<Tensor> {
        self.tensors
            .get(name)
            .cloned()
            .ok_or_else(|| CoreError::Checkpoint(format!("{}: tensor `{name}` is missing", self.path.display())))
    }
}

/// Writes `tensors` and `meta` to `path` atomically.
pub fn save(path: &Path, tensors: &[(String, Tensor)], meta: &CheckpointMeta) -> Result<()> {
    let io = |e: std::io::Error| CoreError::Checkpoint(format!("{}: {e}", path.display()));
    let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let v: Vec<f32> = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        bytes.push((name.clone(), raw, t.dims().to_vec()));
    }
    let views = bytes
        .iter()
        .map(|(n, raw, shape)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), raw).map(|v| (n.clone(), v))
        })
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| CoreError::Checkpoint(format!("{}: {e}", path.display())))?;
    let json = serde_json::to_string(meta).map_err(|e| CoreError::Checkpoint(e.to_string()))?;
    let header = HashMap::from([("macrpo".to_string(), json)]);
    let data = safetensors::serialize(views, Some(header))
        .map_err(|e| CoreError::Checkpoint(format!("{}: {e}", path.display())))?;
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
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
    let (_, header) = safetensors::SafeTensors::read_metadata(&data)
        .map_err(|e| err(format!("not a safetensors checkpoint ({e})")))?;
    let json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("macrpo"))
        .ok_or_else(|| err("no `macrpo` metadata: not a macrpo checkpoint".into()))?;
    let meta: CheckpointMeta = serde_json::from_str(json).map_err(|e| err(format!("bad metadata: {e}")))?;
    if meta.format != FORMAT_VERSION {
        return Err(err(format!("format {} is not the supported {FORMAT_VERSION}", meta.format)));
    }
    let st = safetensors::SafeTensors::deserialize(&data).map_err(|e| err(e.to_string()))?;
    let mut tensors = HashMap::new();
    for name in st.names() {
        let view = st.tensor(name).map_err(|e| err(e.to_string()))?;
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
            extra: Some(serde_json::json!({ "stage": 2 })),
        };
        save(&p, &[("actor.w".into(), t)], &meta).unwrap();
        let l = load(&p).unwrap();
        assert_eq!(l.meta, meta);
        assert_eq!(l.get("actor.w").unwrap().to_vec2::<f32>().unwrap(), vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        assert!(l.get("nope").unwrap_err().to_string().contains("nope"));
        let data = std::fs::read(&p).unwrap();
        std::fs::write(&p, &data[..data.len() / 2]).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("c.safetensors"), "{e}");
        assert!(!dir.path().join("c.safetensors.tmp").exists());
    }
}
