//! Fused CPU kernels for the actor's and critic's `Linear -> tanh -> LSTM -> Linear` net (and
//! its feed-forward variant): a forward over a batch of training windows that keeps what its
//! backward needs, the backward through time written by hand, and an allocation-free single
//! step for rollout inference.
//!
//! Why by hand: candle's stock ops run this workload 2.4-3.8x slower than PyTorch
//! (`shared/spec/candle.md`) because every gate, slice and activation is a separate tensor op
//! with its own allocation and pass over memory. Here every time step is one `gemm` call for the
//! recurrent product (the input products of all steps are one call up front), the gate
//! activations and the cell update are one vectorised pass, and the weight gradients of all
//! steps are one `gemm` call each. The batch is cut into one chunk per rayon thread; chunks
//! run in parallel and their gradients are summed in chunk order, so a run is reproducible for
//! a given thread count.
//!
//! The stock candle path ([`crate::nn::Net::window`]) stays the reference: tests check the
//! outputs and gradients of the two agree.
//!
//! Layouts are row-major and batch-major: the row of sequence `b` at window step `t` is
//! `b * L + t`, the same order as the stock path's outputs.

pub mod gemm;
pub mod math;

use crate::nn::{Core, Net};
use crate::{CoreError, Result};
use candle_core::DType;
use gemm::{MatMut, MatRef, matmul};
use rayon::prelude::*;

fn host(v: &candle_core::Var) -> Result<Vec<f32>> {
    Ok(v.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1()?)
}

#[derive(Debug, Clone)]
enum HostCore {
    Lstm {
        /// `[4H, H]`.
        w_ih: Vec<f32>,
        /// `[4H, H]`.
        w_hh: Vec<f32>,
        /// `b_ih + b_hh`, `[4H]`.
        bias: Vec<f32>,
    },
    Linear {
        /// `[H, H]`.
        w: Vec<f32>,
        /// `[H]`.
        b: Vec<f32>,
    },
}

/// A host (f32) copy of a [`Net`]'s weights, on which the fused kernels run.
#[derive(Debug, Clone)]
pub struct HostNet {
    n_in: usize,
    hidden: usize,
    n_out: usize,
    fc_w: Vec<f32>,
    fc_b: Vec<f32>,
    core: HostCore,
    out_w: Vec<f32>,
    out_b: Vec<f32>,
}

/// Reusable buffers of [`HostNet::step`], so inference allocates nothing once warm.
#[derive(Debug, Default, Clone)]
pub struct StepScratch {
    z: Vec<f32>,
    gates: Vec<f32>,
    y: Vec<f32>,
}

/// A batch of training windows for [`HostNet::forward`].
#[derive(Debug, Clone, Copy)]
pub struct WindowBatch<'a> {
    /// Inputs `[B * L, in]`, row `b * L + t`.
    pub x: &'a [f32],
    /// Initial hidden state `[B, H]`.
    pub h0: &'a [f32],
    /// Initial cell state `[B, H]`.
    pub c0: &'a [f32],
    /// Sequences B.
    pub batch: usize,
    /// Window length L.
    pub len: usize,
    /// Optional `[B * L]`: zero the recurrent state before this step (an episode start
    /// inside the window). No gradient flows back through a reset.
    pub reset: Option<&'a [bool]>,
}

/// What [`HostNet::forward`] keeps for the backward pass, per chunk.
#[derive(Debug, Clone)]
struct ChunkCache {
    first: usize,
    seqs: usize,
    /// tanh of the input layer `[rows, H]`.
    z: Vec<f32>,
    /// Gate activations i, f, g, o `[rows, 4H]` (LSTM).
    gates: Vec<f32>,
    /// State entering each step `[rows, H]` (LSTM).
    h_prev: Vec<f32>,
    c_prev: Vec<f32>,
    /// tanh of the new cell state (LSTM).
    tanh_c: Vec<f32>,
    /// Output of the middle layer `[rows, H]`.
    y: Vec<f32>,
    /// Net outputs `[rows, out]`.
    out: Vec<f32>,
}

/// The forward pass of a window batch: its outputs and what the backward needs.
#[derive(Debug, Clone)]
pub struct WindowCache {
    chunks: Vec<ChunkCache>,
    batch: usize,
    len: usize,
}

impl WindowCache {
    /// Outputs `[B * L, out]`, row `b * L + t`.
    pub fn outputs(&self) -> Vec<f32> {
        self.chunks.iter().flat_map(|c| c.out.iter().copied()).collect()
    }
}

/// `dst[r, :] = bias` for every row.
#[inline(always)]
fn fill_rows(dst: &mut [f32], bias: &[f32]) {
    for row in dst.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// `acc[j] += sum_r m[r, j]`.
#[inline(always)]
fn add_column_sums(acc: &mut [f32], m: &[f32]) {
    for row in m.chunks_exact(acc.len()) {
        for (a, v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
}

// The cell is written as several short passes over a row rather than one loop: a loop that
// writes seven slices needs so many run-time alias checks that LLVM leaves it scalar, while each
// pass here vectorises.

/// Gate pre-activations i, f, g, o of one row to activations, in place.
#[inline(always)]
fn activate_gates(gates: &mut [f32], n: usize) {
    let (sig_if, rest) = gates.split_at_mut(2 * n);
    let (g, o) = rest.split_at_mut(n);
    for v in sig_if.iter_mut().chain(o.iter_mut()) {
        *v = math::sigmoid(*v);
    }
    math::tanh_slice(g);
}

/// The LSTM cell on one row: `gates` holds the pre-activations i, f, g, o and receives their
/// activations; writes the new `c`, `tanh(c)` and `h`.
#[inline(always)]
fn cell_forward(gates: &mut [f32], c_prev: &[f32], c: &mut [f32], tanh_c: &mut [f32], h: &mut [f32]) {
    let n = c.len();
    activate_gates(gates, n);
    let (gi, gf, gg, go) = (&gates[..n], &gates[n..2 * n], &gates[2 * n..3 * n], &gates[3 * n..4 * n]);
    for ((((c, f), cp), i), g) in c.iter_mut().zip(gf).zip(c_prev).zip(gi).zip(gg) {
        *c = f * cp + i * g;
    }
    for (t, c) in tanh_c.iter_mut().zip(c.iter()) {
        *t = math::tanh(*c);
    }
    for ((h, o), t) in h.iter_mut().zip(go).zip(tanh_c.iter()) {
        *h = o * t;
    }
}

/// The LSTM cell for inference: pre-activations in (activated in place), `c` and `h` updated.
#[inline(always)]
fn cell_step(gates: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    let n = c.len();
    activate_gates(gates, n);
    let (gi, gf, gg, go) = (&gates[..n], &gates[n..2 * n], &gates[2 * n..3 * n], &gates[3 * n..4 * n]);
    for (((c, f), i), g) in c.iter_mut().zip(gf).zip(gi).zip(gg) {
        *c = f * *c + i * g;
    }
    for ((h, o), c) in h.iter_mut().zip(go).zip(c.iter()) {
        *h = o * math::tanh(*c);
    }
}

/// The backward of [`cell_forward`] on one row: from `dh` (total gradient of h) and the
/// carried `dc`, writes the gate pre-activation gradients and replaces `dc` with the gradient
/// of the previous cell state.
#[inline(always)]
fn cell_backward(gates: &[f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32], dgates: &mut [f32]) {
    let n = dc.len();
    let (gi, gf, gg, go) = (&gates[..n], &gates[n..2 * n], &gates[2 * n..3 * n], &gates[3 * n..4 * n]);
    let (di, rest) = dgates.split_at_mut(n);
    let (df, rest) = rest.split_at_mut(n);
    let (dg, d_o) = rest.split_at_mut(n);
    // dc <- total gradient of this step's cell state.
    for (((dc, dh), o), t) in dc.iter_mut().zip(dh).zip(go).zip(tanh_c) {
        *dc += dh * o * (1.0 - t * t);
    }
    for (((d, dh), o), t) in d_o.iter_mut().zip(dh).zip(go).zip(tanh_c) {
        *d = dh * t * o * (1.0 - o);
    }
    for (((d, dc), i), g) in di.iter_mut().zip(dc.iter()).zip(gi).zip(gg) {
        *d = dc * g * i * (1.0 - i);
    }
    for (((d, dc), i), g) in dg.iter_mut().zip(dc.iter()).zip(gi).zip(gg) {
        *d = dc * i * (1.0 - g * g);
    }
    for (((d, dc), f), cp) in df.iter_mut().zip(dc.iter()).zip(gf).zip(c_prev) {
        *d = dc * cp * f * (1.0 - f);
    }
    for (dc, f) in dc.iter_mut().zip(gf) {
        *dc *= f;
    }
}

/// Gradients of every parameter, in [`Net::params`] order.
pub type Gradients = Vec<Vec<f32>>;

impl HostNet {
    /// Copies `net`'s current weights.
    pub fn from_net(net: &Net) -> Result<Self> {
        let core = match &net.core {
            Core::Lstm(l) => {
                let b_ih = host(&l.bias_ih)?;
                let b_hh = host(&l.bias_hh)?;
                HostCore::Lstm {
                    w_ih: host(&l.weight_ih)?,
                    w_hh: host(&l.weight_hh)?,
                    bias: b_ih.iter().zip(&b_hh).map(|(a, b)| a + b).collect(),
                }
            }
            Core::Linear(l) => HostCore::Linear { w: host(&l.weight)?, b: host(&l.bias)? },
        };
        let hidden = net.hidden();
        let fc_w = host(&net.input.weight)?;
        let out_b = host(&net.head.bias)?;
        Ok(HostNet {
            n_in: fc_w.len() / hidden,
            hidden,
            n_out: out_b.len(),
            fc_w,
            fc_b: host(&net.input.bias)?,
            core,
            out_w: host(&net.head.weight)?,
            out_b,
        })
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

    fn check(&self, what: &str, len: usize, want: usize) -> Result<()> {
        if len != want {
            return Err(CoreError::Kernel(format!("{what} has {len} numbers, expected {want}")));
        }
        Ok(())
    }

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
        pulp::Arch::new().dispatch(Step { net: self, x, rows, h, c, out, scratch })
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
        fill_rows(z, &self.fc_b);
        matmul(
            MatMut::new(z, rows, hd),
            MatRef::new(x, rows, self.n_in),
            MatRef::new(&self.fc_w, hd, self.n_in).t(),
            true,
        )?;
        math::tanh_slice(z);
        let y: &[f32] = match &self.core {
            HostCore::Lstm { w_ih, w_hh, bias } => {
                self.check("step hidden state", h.len(), rows * hd)?;
                self.check("step cell state", c.len(), rows * hd)?;
                let g4 = 4 * hd;
                scratch.gates.resize(rows * g4, 0.0);
                let gates = &mut scratch.gates[..rows * g4];
                fill_rows(gates, bias);
                matmul(MatMut::new(gates, rows, g4), MatRef::new(z, rows, hd), MatRef::new(w_ih, g4, hd).t(), true)?;
                matmul(MatMut::new(gates, rows, g4), MatRef::new(h, rows, hd), MatRef::new(w_hh, g4, hd).t(), true)?;
                for (r, g) in gates.chunks_exact_mut(g4).enumerate() {
                    cell_step(g, &mut c[r * hd..(r + 1) * hd], &mut h[r * hd..(r + 1) * hd]);
                }
                h
            }
            HostCore::Linear { w, b } => {
                scratch.y.resize(rows * hd, 0.0);
                let y = &mut scratch.y[..rows * hd];
                fill_rows(y, b);
                matmul(MatMut::new(y, rows, hd), MatRef::new(z, rows, hd), MatRef::new(w, hd, hd).t(), true)?;
                math::tanh_slice(y);
                y
            }
        };
        fill_rows(out, &self.out_b);
        matmul(
            MatMut::new(out, rows, self.n_out),
            MatRef::new(y, rows, hd),
            MatRef::new(&self.out_w, self.n_out, hd).t(),
            true,
        )
    }

    /// The forward pass over a batch of windows, in parallel over one chunk of sequences per
    /// rayon thread.
    pub fn forward(&self, b: &WindowBatch<'_>) -> Result<WindowCache> {
        let hd = self.hidden;
        self.check("window inputs", b.x.len(), b.batch * b.len * self.n_in)?;
        self.check("window initial hidden state", b.h0.len(), b.batch * hd)?;
        self.check("window initial cell state", b.c0.len(), b.batch * hd)?;
        if let Some(r) = b.reset {
            self.check("window resets", r.len(), b.batch * b.len)?;
        }
        let ranges = chunk_ranges(b.batch);
        let chunks = ranges
            .into_par_iter()
            .map(|(first, seqs)| self.forward_chunk(b, first, seqs))
            .collect::<Result<Vec<_>>>()?;
        Ok(WindowCache { chunks, batch: b.batch, len: b.len })
    }

    fn forward_chunk(&self, b: &WindowBatch<'_>, first: usize, seqs: usize) -> Result<ChunkCache> {
        pulp::Arch::new().dispatch(ForwardChunk { net: self, b, first, seqs })
    }

    #[inline(always)]
    fn forward_chunk_body(&self, b: &WindowBatch<'_>, first: usize, seqs: usize) -> Result<ChunkCache> {
        let (hd, l, ni) = (self.hidden, b.len, self.n_in);
        let rows = seqs * l;
        let x = &b.x[first * l * ni..(first + seqs) * l * ni];
        let mut z = vec![0.0f32; rows * hd];
        fill_rows(&mut z, &self.fc_b);
        matmul(MatMut::new(&mut z, rows, hd), MatRef::new(x, rows, ni), MatRef::new(&self.fc_w, hd, ni).t(), true)?;
        math::tanh_slice(&mut z);
        let mut cache = ChunkCache {
            first,
            seqs,
            z,
            gates: Vec::new(),
            h_prev: Vec::new(),
            c_prev: Vec::new(),
            tanh_c: Vec::new(),
            y: vec![0.0f32; rows * hd],
            out: vec![0.0f32; rows * self.n_out],
        };
        match &self.core {
            HostCore::Lstm { w_ih, w_hh, bias } => {
                let g4 = 4 * hd;
                let mut gates = vec![0.0f32; rows * g4];
                fill_rows(&mut gates, bias);
                let z = &cache.z;
                matmul(
                    MatMut::new(&mut gates, rows, g4),
                    MatRef::new(z, rows, hd),
                    MatRef::new(w_ih, g4, hd).t(),
                    true,
                )?;
                let mut h_prev = vec![0.0f32; rows * hd];
                let mut c_prev = vec![0.0f32; rows * hd];
                let mut c = vec![0.0f32; rows * hd];
                let mut tanh_c = vec![0.0f32; rows * hd];
                let h = &mut cache.y;
                for t in 0..l {
                    for q in 0..seqs {
                        let at = (q * l + t) * hd..(q * l + t + 1) * hd;
                        let reset = b.reset.is_some_and(|r| r[(first + q) * l + t]);
                        if reset {
                            h_prev[at.clone()].fill(0.0);
                            c_prev[at].fill(0.0);
                        } else if t == 0 {
                            let s = (first + q) * hd..(first + q + 1) * hd;
                            h_prev[at.clone()].copy_from_slice(&b.h0[s.clone()]);
                            c_prev[at].copy_from_slice(&b.c0[s]);
                        } else {
                            let before = at.start - hd..at.start;
                            h_prev[at.clone()].copy_from_slice(&h[before.clone()]);
                            c_prev[at].copy_from_slice(&c[before]);
                        }
                    }
                    matmul(
                        MatMut::strided(&mut gates, t * g4, seqs, g4, l * g4),
                        MatRef::strided(&h_prev, t * hd, seqs, hd, l * hd),
                        MatRef::new(w_hh, g4, hd).t(),
                        true,
                    )?;
                    for q in 0..seqs {
                        let row = q * l + t;
                        let s = row * hd..(row + 1) * hd;
                        cell_forward(
                            &mut gates[row * g4..(row + 1) * g4],
                            &c_prev[s.clone()],
                            &mut c[s.clone()],
                            &mut tanh_c[s.clone()],
                            &mut h[s],
                        );
                    }
                }
                cache.gates = gates;
                cache.h_prev = h_prev;
                cache.c_prev = c_prev;
                cache.tanh_c = tanh_c;
            }
            HostCore::Linear { w, b: bias } => {
                fill_rows(&mut cache.y, bias);
                matmul(
                    MatMut::new(&mut cache.y, rows, hd),
                    MatRef::new(&cache.z, rows, hd),
                    MatRef::new(w, hd, hd).t(),
                    true,
                )?;
                math::tanh_slice(&mut cache.y);
            }
        }
        fill_rows(&mut cache.out, &self.out_b);
        let no = self.n_out;
        matmul(
            MatMut::new(&mut cache.out, rows, no),
            MatRef::new(&cache.y, rows, hd),
            MatRef::new(&self.out_w, no, hd).t(),
            true,
        )?;
        Ok(cache)
    }

    /// Gradients of every parameter ([`Net::params`] order) given `d_out`, the loss gradient
    /// of the outputs `[B * L, out]`; `b` must be the batch `cache` was computed from.
    pub fn backward(&self, b: &WindowBatch<'_>, cache: &WindowCache, d_out: &[f32]) -> Result<Gradients> {
        self.check("output gradient", d_out.len(), cache.batch * cache.len * self.n_out)?;
        if cache.batch != b.batch || cache.len != b.len {
            return Err(CoreError::Kernel("backward got another batch than its forward".into()));
        }
        let parts =
            cache.chunks.par_iter().map(|c| self.backward_chunk(b, c, d_out)).collect::<Result<Vec<Gradients>>>()?;
        let mut parts = parts.into_iter();
        let mut total = parts.next().ok_or_else(|| CoreError::Kernel("empty batch".into()))?;
        for p in parts {
            for (t, g) in total.iter_mut().zip(p) {
                t.iter_mut().zip(g).for_each(|(a, v)| *a += v);
            }
        }
        Ok(total)
    }

    fn backward_chunk(&self, b: &WindowBatch<'_>, c: &ChunkCache, d_out_all: &[f32]) -> Result<Gradients> {
        pulp::Arch::new().dispatch(BackwardChunk { net: self, b, c, d_out: d_out_all })
    }

    #[inline(always)]
    fn backward_chunk_body(&self, b: &WindowBatch<'_>, c: &ChunkCache, d_out_all: &[f32]) -> Result<Gradients> {
        let (hd, l, ni, no) = (self.hidden, b.len, self.n_in, self.n_out);
        let (first, seqs) = (c.first, c.seqs);
        let rows = seqs * l;
        let d_out = &d_out_all[first * l * no..(first + seqs) * l * no];
        let x = &b.x[first * l * ni..(first + seqs) * l * ni];
        let mut g_out_w = vec![0.0f32; no * hd];
        matmul(
            MatMut::new(&mut g_out_w, no, hd),
            MatRef::new(d_out, rows, no).t(),
            MatRef::new(&c.y, rows, hd),
            false,
        )?;
        let mut g_out_b = vec![0.0f32; no];
        add_column_sums(&mut g_out_b, d_out);
        // d_y: gradient of the middle layer's output.
        let mut d_y = vec![0.0f32; rows * hd];
        matmul(MatMut::new(&mut d_y, rows, hd), MatRef::new(d_out, rows, no), MatRef::new(&self.out_w, no, hd), false)?;
        let mut d_z = vec![0.0f32; rows * hd];
        let core_grads: Vec<Vec<f32>> = match &self.core {
            HostCore::Lstm { w_ih, w_hh, .. } => {
                let g4 = 4 * hd;
                let mut d_gates = vec![0.0f32; rows * g4];
                let mut dh_next = vec![0.0f32; seqs * hd];
                let mut dc = vec![0.0f32; seqs * hd];
                let mut dh = vec![0.0f32; hd];
                for t in (0..l).rev() {
                    for q in 0..seqs {
                        let row = q * l + t;
                        let s = row * hd..(row + 1) * hd;
                        let qs = q * hd..(q + 1) * hd;
                        for ((d, a), n) in dh.iter_mut().zip(&d_y[s.clone()]).zip(&dh_next[qs.clone()]) {
                            *d = a + n;
                        }
                        cell_backward(
                            &c.gates[row * g4..(row + 1) * g4],
                            &c.c_prev[s.clone()],
                            &c.tanh_c[s],
                            &dh,
                            &mut dc[qs],
                            &mut d_gates[row * g4..(row + 1) * g4],
                        );
                    }
                    if t > 0 {
                        matmul(
                            MatMut::new(&mut dh_next, seqs, hd),
                            MatRef::strided(&d_gates, t * g4, seqs, g4, l * g4),
                            MatRef::new(w_hh, g4, hd),
                            false,
                        )?;
                    }
                    if let Some(reset) = b.reset {
                        // The state entering a reset step was zeroed: nothing flows to the step before.
                        for q in 0..seqs {
                            if reset[(first + q) * l + t] {
                                dh_next[q * hd..(q + 1) * hd].fill(0.0);
                                dc[q * hd..(q + 1) * hd].fill(0.0);
                            }
                        }
                    }
                }
                let mut g_ih = vec![0.0f32; g4 * hd];
                matmul(
                    MatMut::new(&mut g_ih, g4, hd),
                    MatRef::new(&d_gates, rows, g4).t(),
                    MatRef::new(&c.z, rows, hd),
                    false,
                )?;
                let mut g_hh = vec![0.0f32; g4 * hd];
                matmul(
                    MatMut::new(&mut g_hh, g4, hd),
                    MatRef::new(&d_gates, rows, g4).t(),
                    MatRef::new(&c.h_prev, rows, hd),
                    false,
                )?;
                let mut g_b = vec![0.0f32; g4];
                add_column_sums(&mut g_b, &d_gates);
                matmul(
                    MatMut::new(&mut d_z, rows, hd),
                    MatRef::new(&d_gates, rows, g4),
                    MatRef::new(w_ih, g4, hd),
                    false,
                )?;
                vec![g_ih, g_hh, g_b.clone(), g_b]
            }
            HostCore::Linear { w, .. } => {
                // d_pre = d_y * (1 - y^2), in place.
                for (d, y) in d_y.iter_mut().zip(&c.y) {
                    *d *= 1.0 - y * y;
                }
                let mut g_w = vec![0.0f32; hd * hd];
                matmul(
                    MatMut::new(&mut g_w, hd, hd),
                    MatRef::new(&d_y, rows, hd).t(),
                    MatRef::new(&c.z, rows, hd),
                    false,
                )?;
                let mut g_b = vec![0.0f32; hd];
                add_column_sums(&mut g_b, &d_y);
                matmul(MatMut::new(&mut d_z, rows, hd), MatRef::new(&d_y, rows, hd), MatRef::new(w, hd, hd), false)?;
                vec![g_w, g_b]
            }
        };
        for (d, z) in d_z.iter_mut().zip(&c.z) {
            *d *= 1.0 - z * z;
        }
        let mut g_fc_w = vec![0.0f32; hd * ni];
        matmul(MatMut::new(&mut g_fc_w, hd, ni), MatRef::new(&d_z, rows, hd).t(), MatRef::new(x, rows, ni), false)?;
        let mut g_fc_b = vec![0.0f32; hd];
        add_column_sums(&mut g_fc_b, &d_z);
        let mut grads = vec![g_fc_w, g_fc_b];
        grads.extend(core_grads);
        grads.push(g_out_w);
        grads.push(g_out_b);
        Ok(grads)
    }
}

// The three passes as `pulp` operations: `dispatch` runs `with_simd` inside a function compiled
// for the best instruction set this CPU has (AVX-512, AVX2+FMA, ...), and everything inlined
// into it, the passes' bodies and their elementwise loops, is vectorised for that set. A closure
// would not do: its body is a separate function compiled for the baseline.

struct ForwardChunk<'a> {
    net: &'a HostNet,
    b: &'a WindowBatch<'a>,
    first: usize,
    seqs: usize,
}

impl pulp::WithSimd for ForwardChunk<'_> {
    type Output = Result<ChunkCache>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        self.net.forward_chunk_body(self.b, self.first, self.seqs)
    }
}

struct BackwardChunk<'a> {
    net: &'a HostNet,
    b: &'a WindowBatch<'a>,
    c: &'a ChunkCache,
    d_out: &'a [f32],
}

impl pulp::WithSimd for BackwardChunk<'_> {
    type Output = Result<Gradients>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        self.net.backward_chunk_body(self.b, self.c, self.d_out)
    }
}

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

/// Cuts `batch` sequences into one contiguous chunk per rayon thread (at least 8 sequences a
/// chunk, so small batches are not cut into slivers): `(first, count)` pairs.
fn chunk_ranges(batch: usize) -> Vec<(usize, usize)> {
    let parts = rayon::current_num_threads().min(batch.div_ceil(8)).max(1);
    (0..parts).map(|j| (j * batch / parts, (j + 1) * batch / parts - j * batch / parts)).filter(|r| r.1 > 0).collect()
}
