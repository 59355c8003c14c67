//! One-step inference: [`HostNet::step`] advances many sequences by one step, allocation-free
//! once its [`StepScratch`] is warm (rollout and evaluation).

use super::cell::fill_rows;
use super::gemm::{MatMut, MatRef, matmul};
use super::host_net::{HostCore, HostNet};
use crate::Result;

/// Reusable buffers of [`HostNet::step`], so inference allocates nothing once warm.
#[derive(Debug, Default, Clone)]
pub struct StepScratch {
    z: Vec<f32>,
    gates: Vec<f32>,
    y: Vec<f32>,
}

impl HostNet {
    /// One step for `rows` sequences: `x [rows, in]`, state `h, c [rows, H]` advanced in place
    /// (feed-forward nets leave it alone), outputs into `out [rows, out]`.
    pub fn step(
        &self,
        x: &[f32],
        rows: usize,
        h: &mut [f32],
        c: &mut [f32],
        out: &mut [f32],
        scratch: &mut StepScratch,
    ) -> Result<()> {
        crate::fused::isa::arch().dispatch(Step { net: self, x, rows, h, c, out, scratch })
    }

    #[inline(always)]
    fn step_body(
        &self,
        x: &[f32],
        rows: usize,
        h: &mut [f32],
        c: &mut [f32],
        out: &mut [f32],
        scratch: &mut StepScratch,
    ) -> Result<()> {
        let hd = self.hidden;
        self.check("step input", x.len(), rows * self.n_in)?;
        self.check("step output", out.len(), rows * self.n_out)?;
        scratch.z.resize(rows * hd, 0.0);
        let z = &mut scratch.z[..rows * hd];
        fill_rows(z, self.fc_b());
        matmul(
            MatMut::new(z, rows, hd),
            MatRef::new(x, rows, self.n_in),
            MatRef::new(&self.fc_wt, self.n_in, hd),
            true,
        )?;
        self.accel.tanh_slice(z);
        let y: &[f32] = match &self.core {
            HostCore::Lstm { w_ih_t, w_hh_t, bias, .. } => {
                self.check("step hidden state", h.len(), rows * hd)?;
                self.check("step cell state", c.len(), rows * hd)?;
                let g4 = 4 * hd;
                scratch.gates.resize(rows * g4, 0.0);
                let gates = &mut scratch.gates[..rows * g4];
                fill_rows(gates, bias);
                matmul(MatMut::new(gates, rows, g4), MatRef::new(z, rows, hd), MatRef::new(w_ih_t, hd, g4), true)?;
                matmul(MatMut::new(gates, rows, g4), MatRef::new(h, rows, hd), MatRef::new(w_hh_t, hd, g4), true)?;
                for (r, g) in gates.chunks_exact_mut(g4).enumerate() {
                    self.accel.cell_step(g, &mut c[r * hd..(r + 1) * hd], &mut h[r * hd..(r + 1) * hd]);
                }
                h
            }
            HostCore::Linear { w_t } => {
                scratch.y.resize(rows * hd, 0.0);
                let y = &mut scratch.y[..rows * hd];
                fill_rows(y, self.core_second());
                matmul(MatMut::new(y, rows, hd), MatRef::new(z, rows, hd), MatRef::new(w_t, hd, hd), true)?;
                self.accel.tanh_slice(y);
                y
            }
        };
        fill_rows(out, self.out_b());
        matmul(
            MatMut::new(out, rows, self.n_out),
            MatRef::new(y, rows, hd),
            MatRef::new(&self.out_wt, hd, self.n_out),
            true,
        )
    }
}

// The step as a `pulp` operation, like the window passes (`window.rs` says why).

struct Step<'a> {
    net: &'a HostNet,
    x: &'a [f32],
    rows: usize,
    h: &'a mut [f32],
    c: &'a mut [f32],
    out: &'a mut [f32],
    scratch: &'a mut StepScratch,
}

impl pulp::WithSimd for Step<'_> {
    type Output = Result<()>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        self.net.step_body(self.x, self.rows, self.h, self.c, self.out, self.scratch)
    }
}
