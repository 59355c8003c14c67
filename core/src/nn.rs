//! The actor's and critic's network, `Linear -> tanh -> LSTM -> Linear`, on candle.
//!
//! The recurrent part is the [`Lstm`] module alone (one gate matmul pair per step, PyTorch's
//! layout and gate order i, f, g, o, PyTorch's parameter names), so a fused kernel can replace
//! it without touching the rest. Inputs of a training window arrive as one *untracked* tensor
//! per step: candle's backward of `narrow` pads zeros out to the full tensor, so slicing a
//! tracked tensor at every step makes the backward grow with T^2.

use crate::Result;
use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A named trainable parameter.
#[derive(Debug, Clone)]
pub struct Param {
    /// PyTorch-style dotted name, e.g. `lstm.weight_ih_l0`.
    pub name: String,
    /// The variable.
    pub var: Var,
}

/// Draws `len` numbers uniform in `[-bound, bound]` from `rng` (PyTorch's default init law).
fn uniform(rng: &mut ChaCha8Rng, len: usize, bound: f64) -> Vec<f64> {
    (0..len).map(|_| rng.random_range(-bound..=bound)).collect()
}

fn var_from(values: Vec<f64>, shape: &[usize], dtype: DType, device: &Device) -> Result<Var> {
    let t = Tensor::from_vec(values, shape, device)?.to_dtype(dtype)?;
    Ok(Var::from_tensor(&t)?)
}

/// `y = x W^T + b`.
#[derive(Debug, Clone)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: Var,
    /// `[out]`.
    pub bias: Var,
}

impl Linear {
    /// PyTorch's default initialisation: weight and bias uniform in `±1/sqrt(in)`, scaled by `gain`.
    pub fn new(rng: &mut ChaCha8Rng, n_in: usize, n_out: usize, gain: f64, dtype: DType, dev: &Device) -> Result<Self> {
        let bound = 1.0 / (n_in as f64).sqrt();
        let w: Vec<f64> = uniform(rng, n_in * n_out, bound).into_iter().map(|v| v * gain).collect();
        let b: Vec<f64> = uniform(rng, n_out, bound).into_iter().map(|v| v * gain).collect();
        Ok(Linear { weight: var_from(w, &[n_out, n_in], dtype, dev)?, bias: var_from(b, &[n_out], dtype, dev)? })
    }

    /// `x: [B, in] -> [B, out]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.weight.as_tensor().t()?)?.broadcast_add(self.bias.as_tensor())?)
    }

    fn params(&self, prefix: &str, out: &mut Vec<Param>) {
        out.push(Param { name: format!("{prefix}.weight"), var: self.weight.clone() });
        out.push(Param { name: format!("{prefix}.bias"), var: self.bias.clone() });
    }
}

/// Hidden and cell state of an LSTM, `[B, H]` each.
#[derive(Debug, Clone)]
pub struct LstmState {
    /// Hidden state h.
    pub h: Tensor,
    /// Cell state c.
    pub c: Tensor,
}

impl LstmState {
    /// All-zero state for `batch` sequences.
    pub fn zeros(batch: usize, hidden: usize, dtype: DType, dev: &Device) -> Result<Self> {
        let z = Tensor::zeros((batch, hidden), dtype, dev)?;
        Ok(LstmState { h: z.clone(), c: z })
    }
}

/// One LSTM layer, PyTorch layout: `weight_ih [4H, I]`, `weight_hh [4H, H]`, two biases,
/// gate rows ordered i, f, g, o.
#[derive(Debug, Clone)]
pub struct Lstm {
    /// `[4H, I]`.
    pub weight_ih: Var,
    /// `[4H, H]`.
    pub weight_hh: Var,
    /// `[4H]`.
    pub bias_ih: Var,
    /// `[4H]`.
    pub bias_hh: Var,
    hidden: usize,
}

impl Lstm {
    /// PyTorch's initialisation: everything uniform in `±1/sqrt(H)`.
    pub fn new(rng: &mut ChaCha8Rng, n_in: usize, hidden: usize, dtype: DType, dev: &Device) -> Result<Self> {
        let bound = 1.0 / (hidden as f64).sqrt();
        let g = 4 * hidden;
        Ok(Lstm {
            weight_ih: var_from(uniform(rng, g * n_in, bound), &[g, n_in], dtype, dev)?,
            weight_hh: var_from(uniform(rng, g * hidden, bound), &[g, hidden], dtype, dev)?,
            bias_ih: var_from(uniform(rng, g, bound), &[g], dtype, dev)?,
            bias_hh: var_from(uniform(rng, g, bound), &[g], dtype, dev)?,
            hidden,
        })
    }

    /// Builds an LSTM from given tensors (e.g. PyTorch weights).
    pub fn from_tensors(weight_ih: &Tensor, weight_hh: &Tensor, bias_ih: &Tensor, bias_hh: &Tensor) -> Result<Self> {
        let hidden = weight_hh.dim(1)?;
        Ok(Lstm {
            weight_ih: Var::from_tensor(weight_ih)?,
            weight_hh: Var::from_tensor(weight_hh)?,
            bias_ih: Var::from_tensor(bias_ih)?,
            bias_hh: Var::from_tensor(bias_hh)?,
            hidden,
        })
    }

    /// Hidden width H.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// One step: `x [B, I]`, state `[B, H]` -> new state (its `h` is the output).
    pub fn step(&self, x: &Tensor, state: &LstmState) -> Result<LstmState> {
        let bias = (self.bias_ih.as_tensor() + self.bias_hh.as_tensor())?;
        let gates = (x.matmul(&self.weight_ih.as_tensor().t()?)?
            + state.h.matmul(&self.weight_hh.as_tensor().t()?)?)?
        .broadcast_add(&bias)?;
        let h = self.hidden;
        let i = candle_nn::ops::sigmoid(&gates.narrow(1, 0, h)?)?;
        let f = candle_nn::ops::sigmoid(&gates.narrow(1, h, h)?)?;
        let g = gates.narrow(1, 2 * h, h)?.tanh()?;
        let o = candle_nn::ops::sigmoid(&gates.narrow(1, 3 * h, h)?)?;
        let c = ((f * &state.c)? + (i * g)?)?;
        let h = (o * c.tanh()?)?;
        Ok(LstmState { h, c })
    }

    /// Runs a sequence, one `[B, I]` tensor per step; returns each step's `h` and the final state.
    pub fn sequence(&self, xs: &[Tensor], state: &LstmState) -> Result<(Vec<Tensor>, LstmState)> {
        let mut s = state.clone();
        let mut hs = Vec::with_capacity(xs.len());
        for x in xs {
            s = self.step(x, &s)?;
            hs.push(s.h.clone());
        }
        Ok((hs, s))
    }

    fn params(&self, prefix: &str, out: &mut Vec<Param>) {
        for (n, v) in [
            ("weight_ih_l0", &self.weight_ih),
            ("weight_hh_l0", &self.weight_hh),
            ("bias_ih_l0", &self.bias_ih),
            ("bias_hh_l0", &self.bias_hh),
        ] {
            out.push(Param { name: format!("{prefix}.{n}"), var: v.clone() });
        }
    }
}

/// The middle layer: an LSTM, or (FF ablations) a Linear layer of the same width with tanh.
#[derive(Debug, Clone)]
pub enum Core {
    /// Recurrent.
    Lstm(Lstm),
    /// Feed-forward.
    Linear(Linear),
}

/// `Linear(in -> H) -> tanh -> core(H) -> Linear(H -> out)`.
#[derive(Debug, Clone)]
pub struct Net {
    /// Input layer.
    pub input: Linear,
    /// Middle layer.
    pub core: Core,
    /// Output layer.
    pub head: Linear,
    hidden: usize,
    dtype: DType,
    device: Device,
}

impl Net {
    /// A freshly initialised net; `head_gain` scales the output layer's initial weights.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        seed: u64,
        n_in: usize,
        hidden: usize,
        n_out: usize,
        recurrent: bool,
        head_gain: f64,
        dtype: DType,
        device: &Device,
    ) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let input = Linear::new(&mut rng, n_in, hidden, 1.0, dtype, device)?;
        let core = if recurrent {
            Core::Lstm(Lstm::new(&mut rng, hidden, hidden, dtype, device)?)
        } else {
            Core::Linear(Linear::new(&mut rng, hidden, hidden, 1.0, dtype, device)?)
        };
        let head = Linear::new(&mut rng, hidden, n_out, head_gain, dtype, device)?;
        Ok(Net { input, core, head, hidden, dtype, device: device.clone() })
    }

    /// Hidden width.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The tensors' dtype.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// The tensors' device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Zero state for `batch` sequences (feed-forward nets carry it unused).
    pub fn zero_state(&self, batch: usize) -> Result<LstmState> {
        LstmState::zeros(batch, self.hidden, self.dtype, &self.device)
    }

    /// One step: `x [B, in]` -> (`[B, out]`, new state).
    pub fn step(&self, x: &Tensor, state: &LstmState) -> Result<(Tensor, LstmState)> {
        let z = self.input.forward(x)?.tanh()?;
        let (y, s) = match &self.core {
            Core::Lstm(l) => {
                let s = l.step(&z, state)?;
                (s.h.clone(), s)
            }
            Core::Linear(l) => (l.forward(&z)?.tanh()?, state.clone()),
        };
        Ok((self.head.forward(&y)?, s))
    }

    /// A window: one `[B, in]` tensor per step from `state`; returns `[B * L, out]`
    /// ordered sequence-major (row `b * L + t`).
    pub fn window(&self, xs: &[Tensor], state: &LstmState) -> Result<Tensor> {
        let b = state.h.dim(0)?;
        let zs = xs.iter().map(|x| Ok(self.input.forward(x)?.tanh()?)).collect::<Result<Vec<_>>>()?;
        let ys = match &self.core {
            Core::Lstm(l) => l.sequence(&zs, state)?.0,
            Core::Linear(l) => zs.iter().map(|z| Ok(l.forward(z)?.tanh()?)).collect::<Result<Vec<_>>>()?,
        };
        let y = Tensor::stack(&ys, 1)?.reshape((b * xs.len(), self.hidden))?;
        self.head.forward(&y)
    }

    /// Parameters with PyTorch-style names (`fc.*`, `lstm.*` or `core.*`, `out.*`).
    pub fn params(&self) -> Vec<Param> {
        let mut p = Vec::new();
        self.input.params("fc", &mut p);
        match &self.core {
            Core::Lstm(l) => l.params("lstm", &mut p),
            Core::Linear(l) => l.params("core", &mut p),
        }
        self.head.params("out", &mut p);
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_equals_steps() {
        let dev = Device::Cpu;
        let net = Net::new(3, 4, 8, 2, true, 1.0, DType::F64, &dev).unwrap();
        let xs: Vec<Tensor> = (0..3)
            .map(|t| Tensor::from_vec((0..8).map(|i| (i * t) as f64 * 0.1).collect::<Vec<_>>(), (2, 4), &dev).unwrap())
            .collect();
        let s0 = net.zero_state(2).unwrap();
        let w = net.window(&xs, &s0).unwrap().to_vec2::<f64>().unwrap();
        let mut s = s0;
        for (t, x) in xs.iter().enumerate() {
            let (y, s1) = net.step(x, &s).unwrap();
            s = s1;
            let y = y.to_vec2::<f64>().unwrap();
            for b in 0..2 {
                assert_eq!(w[b * 3 + t], y[b]);
            }
        }
    }

    #[test]
    fn same_seed_same_weights() {
        let dev = Device::Cpu;
        let a = Net::new(1, 4, 8, 2, true, 1.0, DType::F32, &dev).unwrap();
        let b = Net::new(1, 4, 8, 2, true, 1.0, DType::F32, &dev).unwrap();
        for (p, q) in a.params().iter().zip(b.params()) {
            assert_eq!(p.name, q.name);
            let d = (p.var.as_tensor() - q.var.as_tensor()).unwrap().abs().unwrap().sum_all().unwrap();
            assert_eq!(d.to_scalar::<f32>().unwrap(), 0.0);
        }
        assert_eq!(a.params().len(), 8);
    }
}
