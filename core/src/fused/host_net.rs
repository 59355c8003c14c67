//! The host net: a [`HostNet`] holds an f32 copy of a net's parameters and the transposes and
//! sums the kernels read, derived from them.

use super::cell::{Accel, sized};
use crate::nn::{Core, Net};
use crate::{CoreError, Result};
use candle_core::DType;

fn host(v: &candle_core::Var) -> Result<Vec<f32>> {
    Ok(v.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1()?)
}

/// What the kernels need of the middle layer besides its canonical parameters.
#[derive(Debug, Clone)]
pub(super) enum HostCore {
    Lstm {
        /// Transposes of `W_ih` and `W_hh`, `[H, 4H]`, for the forward products.
        w_ih_t: Vec<f32>,
        w_hh_t: Vec<f32>,
        /// `b_ih + b_hh`, `[4H]`.
        bias: Vec<f32>,
    },
    Linear {
        /// The transpose of the core's weight `[H, H]`.
        w_t: Vec<f32>,
    },
}

/// A host (f32) copy of a [`Net`]'s weights, on which the fused kernels run: the parameters
/// in [`Net::params`] order, and the transposes and sums the kernels read, derived from them.
#[derive(Debug, Clone)]
pub struct HostNet {
    pub(super) accel: Accel,
    pub(super) n_in: usize,
    pub(super) hidden: usize,
    pub(super) n_out: usize,
    /// The parameters, flattened, in [`Net::params`] order: input layer weight and bias, the
    /// core's (LSTM: `W_ih`, `W_hh`, `b_ih`, `b_hh`), output layer weight and bias.
    pub(super) params: Vec<Vec<f32>>,
    pub(super) core: HostCore,
    /// Transposes of the input layer's weight `[H, in]` and of the output weight: at these
    /// shapes `gemm` runs the forward products faster with a row-major right-hand side than
    /// with a transposed view (measured: BENCHMARKS.md).
    pub(super) fc_wt: Vec<f32>,
    pub(super) out_wt: Vec<f32>,
}

/// The transpose of a row-major `rows x cols` matrix, in 16 x 16 tiles: the weights are
/// transposed again before every minibatch, and a plain double loop, writing a column at a
/// time, showed in a minibatch's profile (BENCHMARKS.md).
fn transpose_into(t: &mut Vec<f32>, m: &[f32], rows: usize, cols: usize) {
    const TILE: usize = 16;
    let t = sized(t, m.len());
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for r in r0..(r0 + TILE).min(rows) {
                let row = &m[r * cols..(r + 1) * cols];
                for c in c0..(c0 + TILE).min(cols) {
                    t[c * rows + r] = row[c];
                }
            }
        }
    }
}

impl HostNet {
    /// Copies `net`'s current weights.
    pub fn from_net(net: &Net) -> Result<Self> {
        let hidden = net.hidden();
        let params = net.params().iter().map(|p| host(&p.var)).collect::<Result<Vec<_>>>()?;
        let core = match &net.core {
            Core::Lstm(_) => HostCore::Lstm { w_ih_t: Vec::new(), w_hh_t: Vec::new(), bias: Vec::new() },
            Core::Linear(_) => HostCore::Linear { w_t: Vec::new() },
        };
        let (n_in, n_out) = (params[0].len() / hidden, params[params.len() - 1].len());
        let mut host = HostNet {
            accel: Accel::selected()?,
            n_in,
            hidden,
            n_out,
            params,
            core,
            fc_wt: Vec::new(),
            out_wt: Vec::new(),
        };
        host.derive();
        Ok(host)
    }

    /// The parameters, in [`Net::params`] order, to change in place: call
    /// [`HostNet::derive`] afterwards.
    pub fn params_mut(&mut self) -> &mut [Vec<f32>] {
        &mut self.params
    }

    /// The parameters, in [`Net::params`] order.
    pub fn params(&self) -> &[Vec<f32>] {
        &self.params
    }

    /// Recomputes the transposes and sums the kernels read from the parameters, reusing their
    /// buffers.
    pub fn derive(&mut self) {
        let (h, ni, no) = (self.hidden, self.n_in, self.n_out);
        let p = &self.params;
        transpose_into(&mut self.fc_wt, &p[0], h, ni);
        transpose_into(&mut self.out_wt, &p[p.len() - 2], no, h);
        match &mut self.core {
            HostCore::Lstm { w_ih_t, w_hh_t, bias } => {
                rayon::join(|| transpose_into(w_ih_t, &p[2], 4 * h, h), || transpose_into(w_hh_t, &p[3], 4 * h, h));
                bias.clear();
                bias.extend(p[4].iter().zip(&p[5]).map(|(a, b)| a + b));
            }
            HostCore::Linear { w_t } => transpose_into(w_t, &p[2], h, h),
        }
    }

    pub(super) fn fc_b(&self) -> &[f32] {
        &self.params[1]
    }

    /// The core's first weight: `W_ih` of the LSTM, the feed-forward core's weight.
    pub(super) fn core_w(&self) -> &[f32] {
        &self.params[2]
    }

    /// `W_hh` (LSTM), the feed-forward core's bias.
    pub(super) fn core_second(&self) -> &[f32] {
        &self.params[3]
    }

    pub(super) fn out_w(&self) -> &[f32] {
        &self.params[self.params.len() - 2]
    }

    pub(super) fn out_b(&self) -> &[f32] {
        &self.params[self.params.len() - 1]
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.n_in
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.n_out
    }

    /// Hidden width H.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    pub(super) fn check(&self, what: &str, len: usize, want: usize) -> Result<()> {
        if len != want {
            return Err(CoreError::Kernel(format!("{what} has {len} numbers, expected {want}")));
        }
        Ok(())
    }
}
