//! The worker protocol: how the trainer and an env worker (`macrpo-env-worker`, whose Python
//! half is `adapters/python-worker/src/worker.py`) talk over the worker's stdin and stdout.
//!
//! Every message is one frame, little-endian throughout:
//!
//! ```text
//! frame      := length:u32  tag:u8  body        (length counts tag and body)
//! ```
//!
//! Trainer to worker:
//!
//! | tag  | name   | body                                             | reply      |
//! |------|--------|--------------------------------------------------|------------|
//! | 0x01 | CREATE | UTF-8 JSON `{adapter: {module, class, source, modules}, config}` ([`crate::Hosted::adapter`]) | SPEC |
//! | 0x02 | RESET  | slot:u32 has_seed:u8 seed:u64                    | TRANSITION |
//! | 0x03 | STEP   | slot:u32 then f32 actions, `stride` per possible agent (below) | TRANSITION |
//! | 0x04 | CLOSE  | empty                                            | none; the worker exits |
//! | 0x05 | SCENE  | slot:u32                                         | SCENE      |
//! | 0x06 | TIME_STEPS | slot:u32 steps:u32 seed:u64: the worker steps the env itself, random allowed actions ([`macrpo_env::MultiAgentEnv::time_steps_inside`]) | RATE |
//!
//! Worker to trainer:
//!
//! | tag  | name       | body |
//! |------|------------|------|
//! | 0x81 | HELLO      | the 18 bytes `MACRPO-ENV-WORKER\0`, version:u32, UTF-8 JSON `{python, prefix, pid}`; sent once, first |
//! | 0x82 | SPEC       | UTF-8 JSON `{name, agents, observation_spaces, action_spaces, groups?, idle_steps?, notes?}` (`groups`: each agent's group, optional; `idle_steps`: [`macrpo_env::EnvSpec::idle_steps`], default false; `notes`: sentences for `macrpo scenario check`, [`macrpo_env::MultiAgentEnv::notes`]), a space being `{"kind":"box","shape","low","high"}` (infinite bounds as the strings `"inf"`, `"-inf"`) or `{"kind":"discrete","n"}` |
//! | 0x83 | TRANSITION | agents:u32, then per possible agent `flags:u8 reward:f32 width:u32 obs:f32*width [n:u32 mask:u8*n] [len:u32 life:utf8]` (flags below; an inactive agent has width 0; the mask only with flag 16, the life name only with flag 32), then metrics:u32 and per metric `len:u32 name:utf8 value:f64` (only when the step ended the episode), then ended:u8 (1: the env ended the episode at this step, [`macrpo_env::Transition::ended`]) |
//! | 0x84 | SCENE      | UTF-8 JSON of a [`macrpo_env::Scene`] (serde form) made by the adapter's `scene()`, or `null` |
//! | 0x85 | RATE       | UTF-8 JSON `{steps_per_s}` |
//! | 0x8F | ERROR      | UTF-8 JSON `{phase, exception, message, traceback, agent, missing_module, field}` (`field`: the setting a config error concerns, relative to the env's table) |
//!
//! A TRANSITION's flags: 1 active, 2 terminated, 4 truncated, 8 joined (a new life starts in
//! the slot: [`macrpo_env::AgentStep::joined`]), 16 an action mask follows the observation
//! (`n` bytes, each 0 or 1: [`macrpo_env::AgentStep::action_mask`]), 32 a life name follows
//! (of the life that starts here: [`macrpo_env::AgentStep::life`], e.g. a vehicle id); other bits
//! are an error.
//! A STEP's `stride` is the widest action of any agent ([`macrpo_env::EnvSpec::action_stride`]):
//! agent k's action is its first `width_k` numbers at `k * stride`, the rest is padding.
//!
//! A slot is the index of an env in the order of the worker's CREATE messages. Any request may
//! be answered by ERROR. A closed pipe is a dead worker.
//!
//! This is version 5 ([`PROTOCOL_VERSION`]); a worker of another version is refused at its
//! HELLO with the command that rebuilds both.

use crate::groups::group_of_name;
use crate::{BridgeError, Result};
use macrpo_env::{EnvError, EnvSpec, Space, Transition};
use serde::Deserialize;
use std::io::{Read, Write};

/// Version of this protocol; the worker's HELLO must carry the same.
pub const PROTOCOL_VERSION: u32 = 5;
/// The bytes a HELLO body starts with.
pub const MAGIC: &[u8; 18] = b"MACRPO-ENV-WORKER\0";

/// CREATE (trainer to worker).
pub const CREATE: u8 = 0x01;
/// RESET.
pub const RESET: u8 = 0x02;
/// STEP.
pub const STEP: u8 = 0x03;
/// CLOSE.
pub const CLOSE: u8 = 0x04;
/// SCENE request.
pub const SCENE_REQUEST: u8 = 0x05;
/// Trainer to worker: step an env inside the worker and say how fast (a benchmark's baseline).
pub const TIME_STEPS: u8 = 0x06;
/// HELLO (worker to trainer).
pub const HELLO: u8 = 0x81;
/// SPEC.
pub const SPEC: u8 = 0x82;
/// TRANSITION.
pub const TRANSITION: u8 = 0x83;
/// SCENE reply.
pub const SCENE: u8 = 0x84;
/// Worker to trainer: the answer to TIME_STEPS.
pub const RATE: u8 = 0x85;
/// ERROR.
pub const ERROR: u8 = 0x8F;

const ACTIVE: u8 = 1;
const TERMINATED: u8 = 2;
const TRUNCATED: u8 = 4;
const JOINED: u8 = 8;
const MASK: u8 = 16;
const LIFE: u8 = 32;
/// Every flag bit of this version.
const ALL_FLAGS: u8 = ACTIVE | TERMINATED | TRUNCATED | JOINED | MASK | LIFE;

/// Largest frame accepted (a sanity bound against a corrupted stream).
const MAX_FRAME: usize = 256 << 20;

/// Writes one frame.
pub fn write_frame(w: &mut impl Write, tag: u8, body: &[u8]) -> std::io::Result<()> {
    let len = u32::try_from(body.len() + 1)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "frame too long"))?;
    w.write_all(&len.to_le_bytes())?;
    w.write_all(&[tag])?;
    w.write_all(body)?;
    w.flush()
}

/// Reads one frame into `body` (reused) and returns its tag; `Ok(None)` at a clean end of stream.
pub fn read_frame(r: &mut impl Read, body: &mut Vec<u8>) -> std::io::Result<Option<u8>> {
    let mut header = [0u8; 5];
    let mut got = 0;
    while got < header.len() {
        match r.read(&mut header[got..]) {
            Ok(0) => {
                return if got == 0 {
                    Ok(None)
                } else {
                    Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "stream ended inside a frame header"))
                };
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    let len = u32::from_le_bytes([header[0], header[1], header[2], header[3]]) as usize;
    if len == 0 || len > MAX_FRAME {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("bad frame length {len}")));
    }
    body.resize(len - 1, 0);
    r.read_exact(body)?;
    Ok(Some(header[4]))
}

/// A RESET body.
pub fn reset_body(slot: u32, seed: Option<u64>, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&slot.to_le_bytes());
    out.push(u8::from(seed.is_some()));
    out.extend_from_slice(&seed.unwrap_or(0).to_le_bytes());
}

/// A STEP body.
pub fn step_body(slot: u32, actions: &[f32], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(4 + 4 * actions.len());
    out.extend_from_slice(&slot.to_le_bytes());
    for a in actions {
        out.extend_from_slice(&a.to_le_bytes());
    }
}

/// Reads little-endian numbers off a byte slice.
struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|e| *e <= self.data.len()).ok_or_else(|| {
            BridgeError::Protocol(format!("TRANSITION ends early: {} bytes, {} more needed", self.data.len(), n))
        })?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_bits(self.u32()?))
    }
    fn f64(&mut self) -> Result<f64> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }
}

/// Decodes a TRANSITION body into `out` (its buffers reused) and the episode metrics it carries.
pub fn decode_transition(body: &[u8], out: &mut Transition, metrics: &mut Vec<(String, f64)>) -> Result<()> {
    let mut c = Cursor { data: body, at: 0 };
    let n = c.u32()? as usize;
    if n > 1 << 20 {
        return Err(BridgeError::Protocol(format!("TRANSITION claims {n} agents")));
    }
    out.agents.resize_with(n, Default::default);
    for (k, a) in out.agents.iter_mut().enumerate() {
        let flags = c.u8()?;
        if flags & !ALL_FLAGS != 0 {
            return Err(BridgeError::Protocol(format!(
                "TRANSITION: agent slot {k} has unknown flags {flags:#04x} (protocol version {PROTOCOL_VERSION})"
            )));
        }
        a.active = flags & ACTIVE != 0;
        a.terminated = flags & TERMINATED != 0;
        a.truncated = flags & TRUNCATED != 0;
        a.joined = flags & JOINED != 0;
        a.life = None;
        a.reward = c.f32()?;
        let width = c.u32()? as usize;
        let raw = c.take(width.checked_mul(4).ok_or_else(|| BridgeError::Protocol("observation too wide".into()))?)?;
        a.obs.clear();
        a.obs.extend(raw.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
        a.action_mask.clear();
        if flags & MASK != 0 {
            let n = c.u32()? as usize;
            for &m in c.take(n)? {
                match m {
                    0 | 1 => a.action_mask.push(m == 1),
                    _ => {
                        return Err(BridgeError::Protocol(format!(
                            "TRANSITION: agent slot {k} has an action mask byte {m} (0 or 1 expected)"
                        )));
                    }
                }
            }
        }
        if flags & LIFE != 0 {
            let len = c.u32()? as usize;
            a.life = Some(String::from_utf8_lossy(c.take(len)?).into_owned());
        }
    }
    metrics.clear();
    let m = c.u32()? as usize;
    for _ in 0..m {
        let len = c.u32()? as usize;
        let name = String::from_utf8_lossy(c.take(len)?).into_owned();
        metrics.push((name, c.f64()?));
    }
    out.ended = match c.u8()? {
        0 => false,
        1 => true,
        b => return Err(BridgeError::Protocol(format!("TRANSITION: ended byte {b} (0 or 1 expected)"))),
    };
    if c.at != body.len() {
        return Err(BridgeError::Protocol(format!("{} stray bytes after a TRANSITION", body.len() - c.at)));
    }
    Ok(())
}

/// Encodes a transition as the worker does (used by tests of the decoder).
pub fn encode_transition(t: &Transition, metrics: &[(String, f64)]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&(t.agents.len() as u32).to_le_bytes());
    for a in &t.agents {
        let flags = (if a.active { ACTIVE } else { 0 })
            | (if a.terminated { TERMINATED } else { 0 })
            | (if a.truncated { TRUNCATED } else { 0 })
            | (if a.joined { JOINED } else { 0 })
            | (if a.action_mask.is_empty() { 0 } else { MASK })
            | (if a.life.is_some() { LIFE } else { 0 });
        out.push(flags);
        out.extend_from_slice(&a.reward.to_le_bytes());
        out.extend_from_slice(&(a.obs.len() as u32).to_le_bytes());
        for v in &a.obs {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if !a.action_mask.is_empty() {
            out.extend_from_slice(&(a.action_mask.len() as u32).to_le_bytes());
            out.extend(a.action_mask.iter().map(|m| u8::from(*m)));
        }
        if let Some(life) = &a.life {
            out.extend_from_slice(&(life.len() as u32).to_le_bytes());
            out.extend_from_slice(life.as_bytes());
        }
    }
    out.extend_from_slice(&(metrics.len() as u32).to_le_bytes());
    for (name, v) in metrics {
        out.extend_from_slice(&(name.len() as u32).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.push(u8::from(t.ended));
    out
}

// The JSON bodies of SPEC and ERROR.

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum WireSpace {
    Box { low: Vec<WireBound>, high: Vec<WireBound> },
    Discrete { n: usize },
}

#[derive(Deserialize)]
#[serde(untagged)]
enum WireBound {
    Number(f64),
    Text(String),
}

#[derive(Deserialize)]
struct WireSpec {
    name: String,
    agents: Vec<String>,
    observation_spaces: Vec<WireSpace>,
    action_spaces: Vec<WireSpace>,
    /// Each agent's group, when the adapter declares them (else the names' prefixes).
    #[serde(default)]
    groups: Option<Vec<String>>,
    /// Steps with no active agent belong to the episode ([`EnvSpec::idle_steps`]).
    #[serde(default)]
    idle_steps: bool,
    /// Facts for `macrpo scenario check` ([`macrpo_env::MultiAgentEnv::notes`]).
    #[serde(default)]
    notes: Vec<String>,
}

#[derive(Deserialize)]
struct WireError {
    phase: String,
    exception: String,
    message: String,
    traceback: String,
    agent: Option<String>,
    missing_module: Option<String>,
    #[serde(default)]
    field: Option<String>,
}

fn bound(b: &WireBound) -> Result<f32> {
    match b {
        WireBound::Number(v) => Ok(*v as f32),
        WireBound::Text(t) if t == "inf" => Ok(f32::INFINITY),
        WireBound::Text(t) if t == "-inf" => Ok(f32::NEG_INFINITY),
        WireBound::Text(t) => Err(BridgeError::Protocol(format!("bad space bound `{t}`"))),
    }
}

fn space(s: &WireSpace) -> Result<Space> {
    Ok(match s {
        WireSpace::Box { low, high } => Space::Box {
            low: low.iter().map(bound).collect::<Result<_>>()?,
            high: high.iter().map(bound).collect::<Result<_>>()?,
        },
        WireSpace::Discrete { n } => Space::Discrete { n: *n },
    })
}

/// The env's spec from a SPEC body; the groups are the declared ones, else the agent names'
/// prefixes ([`group_of_name`]). Whether a group's agents share their spaces is checked where the
/// groups are resolved (a scenario may regroup them: `macrpo_core::groups`).
pub(crate) fn parse_spec(body: &[u8]) -> Result<(EnvSpec, Vec<String>)> {
    let w: WireSpec =
        serde_json::from_slice(body).map_err(|e| BridgeError::Protocol(format!("bad SPEC message: {e}")))?;
    let mut spec = EnvSpec {
        name: w.name,
        agents: w.agents,
        observation_spaces: w.observation_spaces.iter().map(space).collect::<Result<_>>()?,
        action_spaces: w.action_spaces.iter().map(space).collect::<Result<_>>()?,
        groups: Vec::new(),
        idle_steps: w.idle_steps,
    };
    spec.validate().map_err(|e| match e {
        // The env's settings, not the worker, made the space: said as the env says it.
        EnvError::Space { .. } => BridgeError::Env(e),
        e => BridgeError::Protocol(format!("bad SPEC message: {e}")),
    })?;
    spec.groups = match w.groups {
        Some(groups) if groups.len() == spec.agents.len() => groups,
        Some(groups) => {
            return Err(BridgeError::Protocol(format!(
                "bad SPEC message: {} groups for {} agents",
                groups.len(),
                spec.agents.len()
            )));
        }
        None => spec.agents.iter().map(|a| group_of_name(a).to_string()).collect(),
    };
    Ok((spec, w.notes))
}

pub(crate) fn python_error(body: &[u8]) -> BridgeError {
    match serde_json::from_slice::<WireError>(body) {
        Ok(e) => BridgeError::Python(Box::new(crate::PythonException {
            phase: e.phase,
            exception: e.exception,
            message: e.message,
            traceback: e.traceback,
            agent: e.agent,
            missing_module: e.missing_module,
            field: e.field,
        })),
        Err(e) => BridgeError::Protocol(format!("bad ERROR message: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use macrpo_env::AgentStep;

    #[test]
    fn frames_round_trip_and_a_cut_stream_is_an_error() {
        let mut buf = Vec::new();
        write_frame(&mut buf, STEP, b"abc").unwrap();
        write_frame(&mut buf, CLOSE, b"").unwrap();
        assert_eq!(&buf[..5], &[4, 0, 0, 0, STEP]);
        let mut r = &buf[..];
        let mut body = Vec::new();
        assert_eq!(read_frame(&mut r, &mut body).unwrap(), Some(STEP));
        assert_eq!(body, b"abc");
        assert_eq!(read_frame(&mut r, &mut body).unwrap(), Some(CLOSE));
        assert!(body.is_empty());
        assert_eq!(read_frame(&mut r, &mut body).unwrap(), None);
        let mut cut = &buf[..6];
        assert!(read_frame(&mut cut, &mut body).is_err());
        let mut cut = &buf[..3];
        assert!(read_frame(&mut cut, &mut body).is_err());
    }

    #[test]
    fn request_bodies_have_the_documented_layout() {
        let mut b = Vec::new();
        reset_body(3, Some(0x0102), &mut b);
        assert_eq!(b, [3, 0, 0, 0, 1, 2, 1, 0, 0, 0, 0, 0, 0]);
        reset_body(0, None, &mut b);
        assert_eq!(b[4], 0);
        step_body(1, &[1.0, -0.5], &mut b);
        assert_eq!(&b[..4], &[1, 0, 0, 0]);
        assert_eq!(&b[4..8], &1.0f32.to_le_bytes());
        assert_eq!(&b[8..], &(-0.5f32).to_le_bytes());
    }

    #[test]
    fn transitions_round_trip_with_inactive_agents_joins_masks_and_metrics() {
        let t = Transition {
            agents: vec![
                AgentStep {
                    active: true,
                    obs: vec![1.0, 2.0],
                    reward: -100.0,
                    terminated: true,
                    truncated: false,
                    ..Default::default()
                },
                AgentStep::default(),
                AgentStep {
                    active: true,
                    obs: vec![3.0, f32::MAX],
                    reward: 0.5,
                    terminated: false,
                    truncated: true,
                    ..Default::default()
                },
                AgentStep {
                    active: true,
                    obs: vec![-1.0],
                    joined: true,
                    action_mask: vec![false, true, true],
                    ..Default::default()
                },
            ],
            aborted: false,
            ended: true,
        };
        let metrics = vec![("package_distance".to_string(), 12.25)];
        let body = encode_transition(&t, &metrics);
        // The joined agent (after the count and three agents of 17, 9 and 17 bytes): flags
        // 1 | 8 | 16, reward, width 1, one float, then n = 3 and the flags 0 1 1.
        let joined = &body[4 + 17 + 9 + 17..];
        assert_eq!(joined[0], 1 | 8 | 16);
        assert_eq!(&joined[9..13], &(-1.0f32).to_le_bytes());
        assert_eq!(&joined[13..20], &[3, 0, 0, 0, 0, 1, 1]);
        let (mut back, mut m) = (Transition::with_agents(7), Vec::new());
        decode_transition(&body, &mut back, &mut m).unwrap();
        assert_eq!(back, t);
        assert_eq!(m, metrics);
        assert!(decode_transition(&body[..body.len() - 1], &mut back, &mut m).is_err());
        let mut longer = body.clone();
        longer.push(0);
        assert!(decode_transition(&longer, &mut back, &mut m).unwrap_err().to_string().contains("stray"));
    }

    #[test]
    fn a_reused_transition_loses_the_last_masks_and_joins() {
        let with = Transition {
            agents: vec![AgentStep {
                active: true,
                obs: vec![0.0],
                joined: true,
                life: Some("old".into()),
                action_mask: vec![true, false],
                ..Default::default()
            }],
            aborted: false,
            ended: false,
        };
        let without = Transition {
            agents: vec![AgentStep { active: true, obs: vec![1.0], ..Default::default() }],
            aborted: false,
            ended: false,
        };
        let (mut back, mut m) = (Transition::default(), Vec::new());
        decode_transition(&encode_transition(&with, &[]), &mut back, &mut m).unwrap();
        assert_eq!(back, with, "the life name travels");
        decode_transition(&encode_transition(&without, &[]), &mut back, &mut m).unwrap();
        assert_eq!(back, without, "no mask, no join and no life name carried over");
    }

    #[test]
    fn unknown_flags_and_mask_bytes_other_than_0_and_1_are_errors() {
        let t = Transition {
            agents: vec![AgentStep { active: true, obs: vec![], action_mask: vec![true], ..Default::default() }],
            aborted: false,
            ended: false,
        };
        let body = encode_transition(&t, &[]);
        let (mut back, mut m) = (Transition::default(), Vec::new());
        let mut bad = body.clone();
        bad[4] |= 64;
        let err = decode_transition(&bad, &mut back, &mut m).unwrap_err().to_string();
        assert!(err.contains("agent slot 0 has unknown flags 0x51"), "{err}");
        let mut bad = body;
        let at = 4 + 1 + 4 + 4 + 4;
        assert_eq!(bad[at], 1);
        bad[at] = 2;
        let err = decode_transition(&bad, &mut back, &mut m).unwrap_err().to_string();
        assert!(err.contains("agent slot 0 has an action mask byte 2"), "{err}");
    }
}
