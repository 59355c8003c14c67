//! The training windows: the forward over a batch of windows that keeps what its backward needs,
//! the backward through time, the cut of the batch into chunks run in parallel, the pairing of
//! two nets' chunks over the threads, and the chunks' gradients summed in order.

use super::cell::{add_column_sums, fill_rows, sized, zeroed};
use super::gemm::{MatMut, MatRef, matmul};
use super::host_net::{HostCore, HostNet};
use crate::{CoreError, Result};
use rayon::prelude::*;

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

/// What [`HostNet::forward`] keeps for the backward pass, and the backward's buffers, per
/// chunk. Kept between minibatches (see [`WindowCache`]) so the same memory is reused.
///
/// Time-major within the chunk: the row of its sequence `q` at window step `t` is
/// `t * seqs + q`, so a step's rows are one contiguous block, and the states can be kept in
/// `L + 1` blocks where block `t` is what enters step `t` and block `t + 1` what it leaves:
/// the previous step's state is read where it lies, never copied.
#[derive(Debug, Clone, Default)]
struct ChunkCache {
    first: usize,
    seqs: usize,
    /// The chunk's inputs `[rows, in]`, gathered from the batch-major window batch.
    x: Vec<f32>,
    /// tanh of the input layer `[rows, H]`.
    z: Vec<f32>,
    /// Gate activations i, f, g, o `[rows, 4H]` (LSTM).
    gates: Vec<f32>,
    /// Hidden and cell states `[(L + 1) * seqs, H]` (LSTM): block t enters step t (zero after a
    /// reset), block t + 1 receives the step's new state. Without resets, blocks 1..=L of `hs`
    /// are the LSTM's outputs.
    hs: Vec<f32>,
    cs: Vec<f32>,
    /// tanh of each step's new cell state `[rows, H]` (LSTM).
    tanh_c: Vec<f32>,
    /// Output of the middle layer `[rows, H]`: the feed-forward core's, or the LSTM's when the
    /// batch has resets (`hs` then holds zeros where a reset follows).
    y: Vec<f32>,
    /// Whether the LSTM's outputs are in `y` rather than in `hs`.
    y_apart: bool,
    /// Net outputs `[rows, out]`.
    out: Vec<f32>,
    /// Whether a forward filled this cache since the last backward: the backward overwrites
    /// the gate activations with their gradients, so it needs a forward of its own.
    fresh: bool,
    /// Backward buffers: the outputs' gradient, gathered; gradients of y and z (the gate
    /// pre-activations' replace the activations in `gates`); the gradient sent back through h;
    /// the carried cell gradient; one row of dh; this chunk's parameter gradients.
    d_out: Vec<f32>,
    d_y: Vec<f32>,
    d_z: Vec<f32>,
    dh_next: Vec<f32>,
    dc: Vec<f32>,
    dh: Vec<f32>,
    grads: Gradients,
}

/// The forward pass of a window batch: its outputs and what the backward needs. Pass the same
/// cache to every forward so its buffers are reused instead of allocated again.
#[derive(Debug, Clone, Default)]
pub struct WindowCache {
    chunks: Vec<ChunkCache>,
    batch: usize,
    len: usize,
    n_out: usize,
}

impl WindowCache {
    /// Rows `B * L` of the last forward.
    pub fn rows(&self) -> usize {
        self.batch * self.len
    }

    /// The gradients of the last backward, in [`Net::params`](crate::nn::Net::params) order.
    pub fn gradients(&self) -> Result<&Gradients> {
        self.chunks.first().map(|c| &c.grads).ok_or_else(|| CoreError::Kernel("no backward has run".into()))
    }

    /// Per buffer, summed over the chunks, its subnormal numbers and size, as the last forward
    /// and backward left them (after a backward, `gates` holds the gate pre-activations'
    /// gradients).
    pub fn subnormal_census(&self) -> Vec<(&'static str, usize, usize)> {
        let mut rows: Vec<(&'static str, usize, usize)> = Vec::new();
        for c in &self.chunks {
            let buffers: [(&'static str, &[f32]); 14] = [
                ("inputs", &c.x),
                ("input layer tanh", &c.z),
                ("gates (their gradients after a backward)", &c.gates),
                ("hidden states", &c.hs),
                ("cell states", &c.cs),
                ("tanh of cell states", &c.tanh_c),
                ("middle layer outputs", &c.y),
                ("outputs", &c.out),
                ("gradient of outputs", &c.d_out),
                ("gradient of middle layer", &c.d_y),
                ("gradient of input layer", &c.d_z),
                ("gradient through h", &c.dh_next),
                ("gradient of cell states", &c.dc),
                ("gradient of one h row", &c.dh),
            ];
            // After a backward, chunk 0 holds the net's gradients summed over the chunks (the
            // others keep their partial sums, not counted).
            let grads = c.grads.iter().filter(|_| c.first == 0).map(|g| ("parameter gradients", g.as_slice()));
            for (name, x) in buffers.into_iter().chain(grads) {
                let n = crate::float_mode::count_subnormals(x);
                match rows.iter_mut().find(|r| r.0 == name) {
                    Some(r) => {
                        r.1 += n;
                        r.2 += x.len();
                    }
                    None => rows.push((name, n, x.len())),
                }
            }
        }
        rows
    }

    /// Outputs `[B * L, out]`, row `b * L + t`.
    pub fn outputs(&self) -> Vec<f32> {
        let no = self.n_out;
        let mut out = vec![0.0f32; self.batch * self.len * no];
        for c in self.chunks.iter().filter(|_| no > 0) {
            for (row, o) in c.out.chunks_exact(no).enumerate() {
                let at = ((c.first + row % c.seqs) * self.len + row / c.seqs) * no;
                out[at..at + no].copy_from_slice(o);
            }
        }
        out
    }
}

/// Gradients of every parameter, in [`Net::params`](crate::nn::Net::params) order.
pub type Gradients = Vec<Vec<f32>>;

impl HostNet {
    /// The forward pass over a batch of windows into `cache` (its buffers reused), in
    /// parallel over one chunk of sequences per rayon thread.
    pub fn forward(&self, b: &WindowBatch<'_>, cache: &mut WindowCache) -> Result<()> {
        self.prepare(b, cache)?;
        cache.chunks.par_iter_mut().map(|c| self.forward_chunk(b, c)).collect()
    }

    /// The forward passes of two nets (the critic and the actor of a minibatch) in one parallel
    /// loop: task `i` runs chunk `i` of each net, so every thread gets an equal share of both
    /// nets. Run one after the other, each net's few chunks leave threads idle while the other
    /// net's last chunk finishes (the time that idled: BENCHMARKS.md).
    pub fn forward_pair(first: Pass<'_, '_>, second: Pass<'_, '_>) -> Result<()> {
        first.net.prepare(first.batch, first.cache)?;
        second.net.prepare(second.batch, second.cache)?;
        paired(first.cache, second.cache)
            .into_par_iter()
            .with_max_len(1)
            .map(|(x, y)| {
                if let Some(c) = x {
                    first.net.forward_chunk(first.batch, c)?;
                }
                if let Some(c) = y {
                    second.net.forward_chunk(second.batch, c)?;
                }
                Ok(())
            })
            .collect()
    }

    /// The forward passes of any number of nets (the critic and every group's actor) in one
    /// parallel loop, task `i` running chunk `i` of each, as [`HostNet::forward_pair`] does
    /// for two.
    pub fn forward_all(passes: &mut [Pass<'_, '_>]) -> Result<()> {
        for p in passes.iter_mut() {
            p.net.prepare(p.batch, p.cache)?;
        }
        on_chunks(passes, |net, batch, _, c| net.forward_chunk(batch, c))
    }

    /// The backward passes of any number of nets in one parallel loop, as
    /// [`HostNet::forward_all`]; `d_out[j]` is net `j`'s output gradient. The gradients stay
    /// in each cache ([`WindowCache::gradients`]).
    pub fn backward_all(passes: &mut [Pass<'_, '_>], d_out: &[&[f32]]) -> Result<()> {
        if passes.len() != d_out.len() {
            return Err(CoreError::Kernel(format!("{} nets, {} output gradients", passes.len(), d_out.len())));
        }
        for (p, d) in passes.iter().zip(d_out) {
            p.net.check_backward(p.batch, p.cache, d)?;
        }
        on_chunks(passes, |net, batch, j, c| net.backward_chunk(batch, c, d_out[j]))?;
        for p in passes.iter_mut() {
            sum_chunk_gradients(p.cache)?;
        }
        Ok(())
    }

    /// Checks the batch and cuts it into chunks, each with its range of sequences.
    fn prepare(&self, b: &WindowBatch<'_>, cache: &mut WindowCache) -> Result<()> {
        let hd = self.hidden;
        self.check("window inputs", b.x.len(), b.batch * b.len * self.n_in)?;
        self.check("window initial hidden state", b.h0.len(), b.batch * hd)?;
        self.check("window initial cell state", b.c0.len(), b.batch * hd)?;
        if let Some(r) = b.reset {
            self.check("window resets", r.len(), b.batch * b.len)?;
        }
        let ranges = chunk_ranges(b.batch);
        cache.chunks.resize_with(ranges.len(), ChunkCache::default);
        for (c, (first, seqs)) in cache.chunks.iter_mut().zip(ranges) {
            c.first = first;
            c.seqs = seqs;
        }
        cache.batch = b.batch;
        cache.len = b.len;
        // Until this forward has filled them, no chunk may be run backward.
        for c in &mut cache.chunks {
            c.fresh = false;
        }
        cache.n_out = self.n_out;
        Ok(())
    }

    fn forward_chunk(&self, b: &WindowBatch<'_>, c: &mut ChunkCache) -> Result<()> {
        crate::fused::isa::arch().dispatch(ForwardChunk { net: self, b, c })
    }

    #[inline(always)]
    fn forward_chunk_body(&self, b: &WindowBatch<'_>, cache: &mut ChunkCache) -> Result<()> {
        let (hd, l, ni, no) = (self.hidden, b.len, self.n_in, self.n_out);
        let (first, seqs) = (cache.first, cache.seqs);
        let rows = seqs * l;
        let reset = |q: usize, t: usize| b.reset.is_some_and(|r| r[(first + q) * l + t]);
        // Inputs, time-major.
        let x = sized(&mut cache.x, rows * ni);
        for (row, dst) in x.chunks_exact_mut(ni.max(1)).enumerate() {
            let at = ((first + row % seqs) * l + row / seqs) * ni;
            dst.copy_from_slice(&b.x[at..at + ni]);
        }
        let z = sized(&mut cache.z, rows * hd);
        fill_rows(z, self.fc_b());
        matmul(MatMut::new(z, rows, hd), MatRef::new(&cache.x, rows, ni), MatRef::new(&self.fc_wt, ni, hd), true)?;
        self.accel.tanh_slice(z);
        let z = &cache.z;
        match &self.core {
            HostCore::Lstm { w_ih_t, w_hh_t, bias, .. } => {
                let g4 = 4 * hd;
                let gates = sized(&mut cache.gates, rows * g4);
                matmul(MatMut::new(gates, rows, g4), MatRef::new(z, rows, hd), MatRef::new(w_ih_t, hd, g4), false)?;
                let hs = sized(&mut cache.hs, rows * hd + seqs * hd);
                let cs = sized(&mut cache.cs, rows * hd + seqs * hd);
                let tanh_c = sized(&mut cache.tanh_c, rows * hd);
                // With a reset inside the chunk, hs holds the zeroed state entering the reset
                // step and the outputs go to y.
                cache.y_apart = (0..seqs).any(|q| (1..l).any(|t| reset(q, t)));
                let y = sized(&mut cache.y, if cache.y_apart { rows * hd } else { 0 });
                for q in 0..seqs {
                    let (h0, c0) = (&mut hs[q * hd..(q + 1) * hd], &mut cs[q * hd..(q + 1) * hd]);
                    if reset(q, 0) {
                        h0.fill(0.0);
                        c0.fill(0.0);
                    } else {
                        h0.copy_from_slice(&b.h0[(first + q) * hd..(first + q + 1) * hd]);
                        c0.copy_from_slice(&b.c0[(first + q) * hd..(first + q + 1) * hd]);
                    }
                }
                for t in 0..l {
                    let blk = t * seqs;
                    let (h_in, h_out) = hs.split_at_mut((blk + seqs) * hd);
                    matmul(
                        MatMut::new(&mut gates[blk * g4..(blk + seqs) * g4], seqs, g4),
                        MatRef::new(&h_in[blk * hd..], seqs, hd),
                        MatRef::new(w_hh_t, hd, g4),
                        true,
                    )?;
                    let (c_in, c_out) = cs.split_at_mut((blk + seqs) * hd);
                    for q in 0..seqs {
                        let row = blk + q;
                        let s = row * hd..(row + 1) * hd;
                        let next = q * hd..(q + 1) * hd;
                        let h = if cache.y_apart { &mut y[s.clone()] } else { &mut h_out[next.clone()] };
                        self.accel.cell_forward(
                            &mut gates[row * g4..(row + 1) * g4],
                            bias,
                            &c_in[s.clone()],
                            &mut c_out[next.clone()],
                            &mut tanh_c[s.clone()],
                            h,
                        );
                        if cache.y_apart {
                            // The state entering step t + 1: zero where it resets.
                            if t + 1 < l && reset(q, t + 1) {
                                h_out[next.clone()].fill(0.0);
                                c_out[next].fill(0.0);
                            } else {
                                h_out[next].copy_from_slice(&y[s]);
                            }
                        }
                    }
                }
            }
            HostCore::Linear { w_t } => {
                let y = sized(&mut cache.y, rows * hd);
                fill_rows(y, self.core_second());
                matmul(MatMut::new(y, rows, hd), MatRef::new(z, rows, hd), MatRef::new(w_t, hd, hd), true)?;
                self.accel.tanh_slice(y);
            }
        }
        let lstm = matches!(self.core, HostCore::Lstm { .. });
        let out = sized(&mut cache.out, rows * no);
        fill_rows(out, self.out_b());
        let y = if lstm && !cache.y_apart { &cache.hs[seqs * hd..(seqs + rows) * hd] } else { &cache.y[..rows * hd] };
        matmul(MatMut::new(out, rows, no), MatRef::new(y, rows, hd), MatRef::new(&self.out_wt, hd, no), true)?;
        cache.fresh = true;
        Ok(())
    }

    /// Gradients of every parameter ([`Net::params`](crate::nn::Net::params) order) given
    /// `d_out`, the loss gradient of the outputs `[B * L, out]`; `b` must be the batch `cache`
    /// was computed from.
    pub fn backward<'c>(
        &self,
        b: &WindowBatch<'_>,
        cache: &'c mut WindowCache,
        d_out: &[f32],
    ) -> Result<&'c Gradients> {
        self.check_backward(b, cache, d_out)?;
        cache.chunks.par_iter_mut().map(|c| self.backward_chunk(b, c, d_out)).collect::<Result<()>>()?;
        sum_chunk_gradients(cache)
    }

    /// The backward passes of two nets in one parallel loop, paired chunk by chunk as in
    /// [`HostNet::forward_pair`]; `d_out` are the two nets' output gradients.
    pub fn backward_pair<'a, 'b>(
        first: Pass<'_, 'a>,
        d_first: &[f32],
        second: Pass<'_, 'b>,
        d_second: &[f32],
    ) -> Result<(&'a Gradients, &'b Gradients)> {
        first.net.check_backward(first.batch, first.cache, d_first)?;
        second.net.check_backward(second.batch, second.cache, d_second)?;
        paired(first.cache, second.cache)
            .into_par_iter()
            .with_max_len(1)
            .map(|(x, y)| {
                if let Some(c) = x {
                    first.net.backward_chunk(first.batch, c, d_first)?;
                }
                if let Some(c) = y {
                    second.net.backward_chunk(second.batch, c, d_second)?;
                }
                Ok(())
            })
            .collect::<Result<()>>()?;
        Ok((sum_chunk_gradients(first.cache)?, sum_chunk_gradients(second.cache)?))
    }

    fn check_backward(&self, b: &WindowBatch<'_>, cache: &WindowCache, d_out: &[f32]) -> Result<()> {
        self.check("output gradient", d_out.len(), cache.batch * cache.len * self.n_out)?;
        if cache.batch != b.batch || cache.len != b.len {
            return Err(CoreError::Kernel("backward got another batch than its forward".into()));
        }
        Ok(())
    }

    fn backward_chunk(&self, b: &WindowBatch<'_>, c: &mut ChunkCache, d_out: &[f32]) -> Result<()> {
        crate::fused::isa::arch().dispatch(BackwardChunk { net: self, b, c, d_out })
    }

    #[inline(always)]
    fn backward_chunk_body(&self, b: &WindowBatch<'_>, c: &mut ChunkCache, d_out_all: &[f32]) -> Result<()> {
        if !std::mem::take(&mut c.fresh) {
            return Err(CoreError::Kernel("a backward needs a forward of its own (the last one used it up)".into()));
        }
        let (hd, l, ni, no) = (self.hidden, b.len, self.n_in, self.n_out);
        let (first, seqs) = (c.first, c.seqs);
        let rows = seqs * l;
        // The outputs' gradient, time-major.
        let d_out = sized(&mut c.d_out, rows * no);
        for (row, dst) in d_out.chunks_exact_mut(no.max(1)).enumerate() {
            let at = ((first + row % seqs) * l + row / seqs) * no;
            dst.copy_from_slice(&d_out_all[at..at + no]);
        }
        // (size, summed row by row): the weight gradients are written whole by their products,
        // only the summed bias gradients start from zero (zeroing every buffer, eight chunks a
        // net, showed in a navigation minibatch's profile: BENCHMARKS.md).
        let shapes: Vec<(usize, bool)> = match &self.core {
            HostCore::Lstm { .. } => vec![
                (hd * ni, false),
                (hd, true),
                (4 * hd * hd, false),
                (4 * hd * hd, false),
                (4 * hd, true),
                (4 * hd, false),
                (no * hd, false),
                (no, true),
            ],
            HostCore::Linear { .. } => {
                vec![(hd * ni, false), (hd, true), (hd * hd, false), (hd, true), (no * hd, false), (no, true)]
            }
        };
        c.grads.resize_with(shapes.len(), Vec::new);
        for (g, &(n, summed)) in c.grads.iter_mut().zip(&shapes) {
            if summed {
                zeroed(g, n);
            } else {
                sized(g, n);
            }
        }
        let lstm = matches!(self.core, HostCore::Lstm { .. });
        let y = if lstm && !c.y_apart { &c.hs[seqs * hd..(seqs + rows) * hd] } else { &c.y[..rows * hd] };
        let d_out = &c.d_out;
        let k = c.grads.len();
        let (g_fc, rest) = c.grads.split_at_mut(2);
        let (g_core, g_out) = rest.split_at_mut(k - 4);
        matmul(MatMut::new(&mut g_out[0], no, hd), MatRef::new(d_out, rows, no).t(), MatRef::new(y, rows, hd), false)?;
        add_column_sums(&mut g_out[1], d_out);
        // d_y: gradient of the middle layer's output.
        let d_y = sized(&mut c.d_y, rows * hd);
        matmul(MatMut::new(d_y, rows, hd), MatRef::new(d_out, rows, no), MatRef::new(self.out_w(), no, hd), false)?;
        let d_z = sized(&mut c.d_z, rows * hd);
        match &self.core {
            HostCore::Lstm { .. } => {
                let (w_ih, w_hh) = (self.core_w(), self.core_second());
                let g4 = 4 * hd;
                // The gate gradients replace the activations, row by row (a buffer of their
                // own was another 2.6 MB stream per 64 x 40 critic chunk).
                let d_gates = &mut c.gates;
                let dh_next = zeroed(&mut c.dh_next, seqs * hd);
                let dc = zeroed(&mut c.dc, seqs * hd);
                let dh = sized(&mut c.dh, hd);
                // The bias gradient is summed per step, while each row of d_gates is in cache.
                let (g_weights, g_biases) = g_core.split_at_mut(2);
                let g_bias = &mut g_biases[0];
                for t in (0..l).rev() {
                    let blk = t * seqs;
                    for q in 0..seqs {
                        let row = blk + q;
                        let s = row * hd..(row + 1) * hd;
                        let qs = q * hd..(q + 1) * hd;
                        for ((d, a), n) in dh.iter_mut().zip(&d_y[s.clone()]).zip(&dh_next[qs.clone()]) {
                            *d = a + n;
                        }
                        self.accel.cell_backward(
                            &mut d_gates[row * g4..(row + 1) * g4],
                            &c.cs[s.clone()],
                            &c.tanh_c[s],
                            dh,
                            &mut dc[qs],
                        );
                        for (a, d) in g_bias.iter_mut().zip(&d_gates[row * g4..(row + 1) * g4]) {
                            *a += d;
                        }
                    }
                    if t > 0 {
                        matmul(
                            MatMut::new(dh_next, seqs, hd),
                            MatRef::new(&d_gates[blk * g4..(blk + seqs) * g4], seqs, g4),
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
                let d_gates = &c.gates;
                matmul(
                    MatMut::new(&mut g_weights[0], g4, hd),
                    MatRef::new(d_gates, rows, g4).t(),
                    MatRef::new(&c.z, rows, hd),
                    false,
                )?;
                // The states entering the steps, blocks 0..L of hs, as one matrix.
                matmul(
                    MatMut::new(&mut g_weights[1], g4, hd),
                    MatRef::new(d_gates, rows, g4).t(),
                    MatRef::new(&c.hs[..rows * hd], rows, hd),
                    false,
                )?;
                let (b_ih, b_hh) = g_core.split_at_mut(3);
                b_hh[0].copy_from_slice(&b_ih[2]);
                matmul(MatMut::new(d_z, rows, hd), MatRef::new(d_gates, rows, g4), MatRef::new(w_ih, g4, hd), false)?;
            }
            HostCore::Linear { .. } => {
                let w = self.core_w();
                // d_pre = d_y * (1 - y^2), in place.
                for (d, y) in d_y.iter_mut().zip(&c.y) {
                    *d *= 1.0 - y * y;
                }
                matmul(
                    MatMut::new(&mut g_core[0], hd, hd),
                    MatRef::new(d_y, rows, hd).t(),
                    MatRef::new(&c.z, rows, hd),
                    false,
                )?;
                add_column_sums(&mut g_core[1], d_y);
                matmul(MatMut::new(d_z, rows, hd), MatRef::new(d_y, rows, hd), MatRef::new(w, hd, hd), false)?;
            }
        }
        for (d, z) in d_z.iter_mut().zip(&c.z) {
            *d *= 1.0 - z * z;
        }
        matmul(MatMut::new(&mut g_fc[0], hd, ni), MatRef::new(d_z, rows, hd).t(), MatRef::new(&c.x, rows, ni), false)?;
        add_column_sums(&mut g_fc[1], d_z);
        Ok(())
    }
}

// The two window passes as `pulp` operations (and the step, in `step.rs`): `dispatch` runs
// `with_simd` inside a function compiled for the process's instruction set ([`super::isa::arch`]:
// AVX-512, AVX2+FMA or the baseline), and everything inlined into it, the passes' bodies and their elementwise
// loops, is vectorised for that set. A closure would not do: its body is a separate function
// compiled for the baseline.

struct ForwardChunk<'a> {
    net: &'a HostNet,
    b: &'a WindowBatch<'a>,
    c: &'a mut ChunkCache,
}

impl pulp::WithSimd for ForwardChunk<'_> {
    type Output = Result<()>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        self.net.forward_chunk_body(self.b, self.c)
    }
}

struct BackwardChunk<'a> {
    net: &'a HostNet,
    b: &'a WindowBatch<'a>,
    c: &'a mut ChunkCache,
    d_out: &'a [f32],
}

impl pulp::WithSimd for BackwardChunk<'_> {
    type Output = Result<()>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        self.net.backward_chunk_body(self.b, self.c, self.d_out)
    }
}

/// Cuts `batch` sequences into contiguous chunks, `(first, count)` pairs: one on one thread;
/// on several, up to four per thread while chunks keep at least 64 sequences, so a thread that
/// finishes first (cores of a shared VM run at uneven speeds) takes work from a slower one; never
/// more chunks than one per 8 sequences, rounded up. The cut depends only on the batch and the
/// thread count.
fn chunk_ranges(batch: usize) -> Vec<(usize, usize)> {
    let threads = rayon::current_num_threads();
    let parts = if threads > 1 { (4 * threads).min(batch.div_ceil(64)).max(threads) } else { 1 };
    let parts = parts.min(batch.div_ceil(8)).max(1);
    (0..parts).map(|j| (j * batch / parts, (j + 1) * batch / parts - j * batch / parts)).filter(|r| r.1 > 0).collect()
}

/// One net's part of a paired pass: the net, its window batch and its cache.
#[derive(Debug)]
pub struct Pass<'x, 'c> {
    /// The net.
    pub net: &'x HostNet,
    /// Its window batch.
    pub batch: &'x WindowBatch<'x>,
    /// Its forward's cache.
    pub cache: &'c mut WindowCache,
}

/// Chunk `i` of both caches side by side (None where one cache has fewer chunks).
type ChunkPair<'c> = (Option<&'c mut ChunkCache>, Option<&'c mut ChunkCache>);

fn paired<'c>(first: &'c mut WindowCache, second: &'c mut WindowCache) -> Vec<ChunkPair<'c>> {
    let n = first.chunks.len().max(second.chunks.len());
    let (mut xs, mut ys) = (first.chunks.iter_mut(), second.chunks.iter_mut());
    (0..n).map(|_| (xs.next(), ys.next())).collect()
}

/// Runs `f(net, batch, j, chunk)` on every chunk of every pass `j` in one parallel loop, task
/// `i` holding chunk `i` of each pass.
fn on_chunks(
    passes: &mut [Pass<'_, '_>],
    f: impl Fn(&HostNet, &WindowBatch<'_>, usize, &mut ChunkCache) -> Result<()> + Sync,
) -> Result<()> {
    let nets: Vec<(&HostNet, &WindowBatch<'_>)> = passes.iter().map(|p| (p.net, p.batch)).collect();
    interleaved(passes.iter_mut().map(|p| &mut *p.cache))
        .into_par_iter()
        .with_max_len(1)
        .map(|task| task.into_iter().try_for_each(|(j, c)| f(nets[j].0, nets[j].1, j, c)))
        .collect()
}

/// Task `i`: chunk `i` of every cache that has one, with the cache's index.
fn interleaved<'c>(caches: impl Iterator<Item = &'c mut WindowCache>) -> Vec<Vec<(usize, &'c mut ChunkCache)>> {
    let mut tasks: Vec<Vec<(usize, &'c mut ChunkCache)>> = Vec::new();
    for (j, cache) in caches.enumerate() {
        for (i, c) in cache.chunks.iter_mut().enumerate() {
            if tasks.len() <= i {
                tasks.push(Vec::new());
            }
            tasks[i].push((j, c));
        }
    }
    tasks
}

/// Sums the chunks' gradients into the first, in chunk order (reproducible).
fn sum_chunk_gradients(cache: &mut WindowCache) -> Result<&Gradients> {
    let (head, rest) = cache.chunks.split_first_mut().ok_or_else(|| CoreError::Kernel("empty batch".into()))?;
    for other in rest.iter() {
        for (t, g) in head.grads.iter_mut().zip(&other.grads) {
            t.iter_mut().zip(g).for_each(|(a, v)| *a += v);
        }
    }
    Ok(&head.grads)
}
