//! The LSTM cell passes on one row (portable, vectorised by the compiler), the choice between
//! them and the AVX-512 and AVX2 ones of [`super::simd`], and the small row helpers the passes
//! share.

use super::math;
#[cfg(target_arch = "x86_64")]
use super::simd;

/// Which cell passes run: those of [`simd`] for the process's instruction set
/// ([`super::isa::selected`]: the widest the CPU has unless `MACRPO_ISA` forces one) where the
/// hidden width is a whole number of its vectors, else the portable ones.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Accel {
    #[cfg(target_arch = "x86_64")]
    isa: Option<simd::Isa>,
}

impl Accel {
    /// The passes of the process's instruction set; an error when `MACRPO_ISA` is unusable.
    pub(super) fn selected() -> crate::Result<Self> {
        let isa = super::isa::selected()?;
        #[cfg(target_arch = "x86_64")]
        {
            Ok(Accel { isa: simd::Isa::of(isa) })
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = isa;
            Ok(Accel {})
        }
    }

    #[inline(always)]
    pub(super) fn tanh_slice(self, xs: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = self.isa {
            return simd::tanh_slice(isa, xs);
        }
        math::tanh_slice(xs)
    }

    #[inline(always)]
    pub(super) fn cell_forward(
        self,
        gates: &mut [f32],
        bias: &[f32],
        c_prev: &[f32],
        c: &mut [f32],
        tanh_c: &mut [f32],
        h: &mut [f32],
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = self.isa
            && simd::cell_forward(isa, gates, bias, c_prev, c, tanh_c, h)
        {
            return;
        }
        cell_forward(gates, bias, c_prev, c, tanh_c, h)
    }

    #[inline(always)]
    pub(super) fn cell_step(self, gates: &mut [f32], c: &mut [f32], h: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = self.isa
            && simd::cell_step(isa, gates, c, h)
        {
            return;
        }
        cell_step(gates, c, h)
    }

    #[inline(always)]
    pub(super) fn cell_backward(self, gates: &mut [f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(isa) = self.isa
            && simd::cell_backward(isa, gates, c_prev, tanh_c, dh, dc)
        {
            return;
        }
        cell_backward(gates, c_prev, tanh_c, dh, dc)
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
    math::sigmoid_slice(sig_if);
    math::tanh_slice(g);
    math::sigmoid_slice(o);
}

/// The LSTM cell on one row: `gates` holds the pre-activations i, f, g, o and receives their
/// activations; writes the new `c`, `tanh(c)` and `h`.
#[inline(always)]
pub(super) fn cell_forward(
    gates: &mut [f32],
    bias: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    tanh_c: &mut [f32],
    h: &mut [f32],
) {
    let n = c.len();
    // The bias is added here, where the row is in cache, rather than in a pass over all rows
    // before the input product.
    for (g, b) in gates.iter_mut().zip(bias) {
        *g += b;
    }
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
pub(super) fn cell_step(gates: &mut [f32], c: &mut [f32], h: &mut [f32]) {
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

/// The backward of [`cell_forward`] on one row, in place: `gates` holds the activations
/// i, f, g, o and receives the gradients of their pre-activations; from `dh` (total gradient
/// of h) and the carried `dc`, which becomes the gradient of the previous cell state. Each
/// gate's slot is overwritten only after its last read.
#[inline(always)]
pub(super) fn cell_backward(gates: &mut [f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32]) {
    let n = dc.len();
    let (gi, rest) = gates.split_at_mut(n);
    let (gf, rest) = rest.split_at_mut(n);
    let (gg, go) = rest.split_at_mut(n);
    // dc <- total gradient of this step's cell state.
    for (((dc, dh), o), t) in dc.iter_mut().zip(dh).zip(go.iter()).zip(tanh_c) {
        *dc += dh * o * (1.0 - t * t);
    }
    for ((o, dh), t) in go.iter_mut().zip(dh).zip(tanh_c) {
        *o = dh * t * *o * (1.0 - *o);
    }
    for ((i, g), dc) in gi.iter_mut().zip(gg.iter_mut()).zip(dc.iter()) {
        let (iv, gv) = (*i, *g);
        *i = dc * gv * iv * (1.0 - iv);
        *g = dc * iv * (1.0 - gv * gv);
    }
    for ((f, dc), cp) in gf.iter_mut().zip(dc.iter_mut()).zip(c_prev) {
        let fv = *f;
        *f = *dc * cp * fv * (1.0 - fv);
        *dc *= fv;
    }
}

/// `v` with exactly `n` elements, reusing its memory. The contents are stale: callers
/// overwrite every element or zero it.
#[inline(always)]
pub(super) fn sized(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() != n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// `v` with exactly `n` zeros.
#[inline(always)]
pub(super) fn zeroed(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    let s = sized(v, n);
    s.fill(0.0);
    s
}

/// `dst[r, :] = bias` for every row.
#[inline(always)]
pub(super) fn fill_rows(dst: &mut [f32], bias: &[f32]) {
    for row in dst.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// `acc[j] += sum_r m[r, j]`, summed in f64: these sums run over every row of a chunk, and the
/// loss gradients they add up often cancel, where an f32 sum in one row order or another
/// differs from the reference in the last digits that matter.
pub(super) fn add_column_sums(acc: &mut [f32], m: &[f32]) {
    let mut sum = vec![0.0f64; acc.len()];
    for row in m.chunks_exact(acc.len()) {
        for (a, v) in sum.iter_mut().zip(row) {
            *a += f64::from(*v);
        }
    }
    for (a, s) in acc.iter_mut().zip(sum) {
        *a = (f64::from(*a) + s) as f32;
    }
}
