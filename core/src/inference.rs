//! One-step inference on the host: the actor as collection uses it, recurrent states kept
//! between steps, a net stepped over many sequences at once, and the critic's input rows.
//! Shared by the episode loop ([`crate::episode`]) and the critic's pass
//! ([`crate::rollout::evaluate_critic_and_advantages`]).

use crate::Result;
use crate::config::Kernels;
use crate::fused::{HostNet, StepScratch};
use crate::groups::GroupPlan;
use crate::nn::{LstmState, Net};
use crate::policy::ActionHead;
use candle_core::Tensor;

/// Writes an action as critic input: one-hot for discrete, the vector for continuous.
pub fn encode_action(head: ActionHead, action: &[f32], out: &mut [f32]) {
    match head {
        ActionHead::Categorical { n } => {
            let a = action[0] as usize;
            if a < n {
                out[a] = 1.0;
            }
        }
        ActionHead::Gaussian { .. } => out.copy_from_slice(action),
    }
}

/// One group's actor as the episode loop uses it.
#[derive(Debug)]
pub struct GroupActorRef<'a> {
    /// The actor network.
    pub net: &'a Net,
    /// Its head.
    pub head: ActionHead,
    /// The Gaussian log-std (empty for categorical).
    pub log_std: Vec<f32>,
}

/// Every group's actor as the episode loop uses it.
#[derive(Debug)]
pub struct ActorRef<'a> {
    /// Per group, its actor.
    pub groups: Vec<GroupActorRef<'a>>,
    /// Which agent is in which group.
    pub plan: &'a GroupPlan,
    /// Which implementation runs them.
    pub kernels: Kernels,
}

impl<'a> ActorRef<'a> {
    /// The actors of `learner` as they are now.
    pub fn of(learner: &'a crate::ppo::Learner) -> Result<Self> {
        let groups = learner
            .actors
            .iter()
            .map(|a| Ok(GroupActorRef { net: &a.net, head: a.head, log_std: a.log_std_host()? }))
            .collect::<Result<_>>()?;
        Ok(ActorRef { groups, plan: &learner.plan, kernels: learner.kernels })
    }
}

/// Actor recurrent states of every (env, agent), kept on the host between steps.
#[derive(Debug, Clone, PartialEq)]
pub struct HostState {
    /// `[rows, H]`.
    pub h: Vec<f32>,
    /// `[rows, H]`.
    pub c: Vec<f32>,
    /// Width H.
    pub hidden: usize,
}

impl HostState {
    /// Zeros for `rows` sequences.
    pub fn zeros(rows: usize, hidden: usize) -> Self {
        HostState { h: vec![0.0; rows * hidden], c: vec![0.0; rows * hidden], hidden }
    }

    /// Zeroes row `r` (episode start).
    pub fn reset_row(&mut self, r: usize) {
        let hd = self.hidden;
        self.h[r * hd..(r + 1) * hd].iter_mut().for_each(|v| *v = 0.0);
        self.c[r * hd..(r + 1) * hd].iter_mut().for_each(|v| *v = 0.0);
    }

    /// As tensors.
    pub fn to_tensors(&self, net: &Net) -> Result<LstmState> {
        let rows = self.h.len() / self.hidden;
        let h = Tensor::from_slice(&self.h, (rows, self.hidden), net.device())?.to_dtype(net.dtype())?;
        let c = Tensor::from_slice(&self.c, (rows, self.hidden), net.device())?.to_dtype(net.dtype())?;
        Ok(LstmState { h, c })
    }

    /// Copies tensors back.
    pub fn load(&mut self, s: &LstmState) -> Result<()> {
        self.h = s.h.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1()?;
        self.c = s.c.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1()?;
        Ok(())
    }
}

/// A net run one step at a time over many sequences (rollout and evaluation inference): the
/// fused kernel on a host copy of the weights, allocation-free once warm, or the stock ops.
#[derive(Debug)]
pub enum StepNet<'a> {
    /// candle's ops.
    Stock(&'a Net),
    /// The fused kernel.
    Fused {
        /// Weights.
        host: Box<HostNet>,
        /// Reused buffers.
        scratch: StepScratch,
    },
}

impl<'a> StepNet<'a> {
    /// `net` as it is now (the fused variant copies its weights once).
    pub fn new(net: &'a Net, kernels: Kernels) -> Result<Self> {
        if kernels == Kernels::Fused && net.dtype() == candle_core::DType::F32 && net.device().is_cpu() {
            Ok(StepNet::Fused { host: Box::new(HostNet::from_net(net)?), scratch: StepScratch::default() })
        } else {
            Ok(StepNet::Stock(net))
        }
    }

    /// One step on `rows` input rows `x` from `state` (advanced in place); the outputs,
    /// row-major, go to `out`, which is resized to fit.
    pub fn step(&mut self, x: &[f32], rows: usize, state: &mut HostState, out: &mut Vec<f32>) -> Result<()> {
        match self {
            StepNet::Fused { host, scratch } => {
                out.resize(rows * host.outputs(), 0.0);
                host.step(x, rows, &mut state.h, &mut state.c, out, scratch)
            }
            StepNet::Stock(net) => {
                let x = Tensor::from_slice(x, (rows, x.len() / rows.max(1)), net.device())?.to_dtype(net.dtype())?;
                let (y, s) = net.step(&x, &state.to_tensors(net)?)?;
                state.load(&s)?;
                *out = y.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1()?;
                Ok(())
            }
        }
    }
}
