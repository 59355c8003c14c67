//! The optimiser: Adam (its moments, the vectorised step loops), the gradients of a loss,
//! their global norm and PyTorch-style grad-norm clipping.

use crate::nn::Param;
use crate::{CoreError, Result};
use candle_core::{DType, Tensor};
use rayon::prelude::*;

/// Adam with PyTorch's defaults (betas 0.9, 0.999, eps 1e-8, no weight decay). Written here
/// rather than taken from candle because candle's optimizer keeps its moments private, and a
/// checkpoint must hold them. The moments live on the host at the parameters' precision (as
/// PyTorch computes them), and each step is one host loop per parameter, the parameters in
/// parallel: cheaper than the dozen candle ops per parameter of the same step in candle, and,
/// with the moments kept on the host, one copy of each weight in and out instead of four
/// tensors built and read back per parameter (what the candle ops cost: BENCHMARKS.md,
/// "Figures behind the code's comments").
#[derive(Debug)]
pub struct Adam {
    params: Vec<Param>,
    m: Vec<Moment>,
    v: Vec<Moment>,
    /// Steps taken.
    pub step: u64,
    /// Current learning rate.
    pub lr: f64,
}

/// One moment of one parameter, flattened, at the parameter's precision.
#[derive(Debug, Clone)]
enum Moment {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

impl Moment {
    fn zeros(t: &Tensor) -> Self {
        match t.dtype() {
            DType::F64 => Moment::F64(vec![0.0; t.elem_count()]),
            _ => Moment::F32(vec![0.0; t.elem_count()]),
        }
    }

    fn to_tensor(&self, like: &Tensor) -> Result<Tensor> {
        Ok(match self {
            Moment::F32(x) => Tensor::from_slice(x, like.dims(), like.device())?,
            Moment::F64(x) => Tensor::from_slice(x, like.dims(), like.device())?,
        })
    }

    fn from_tensor(t: &Tensor, like: &Tensor) -> Result<Self> {
        let flat = t.flatten_all()?;
        Ok(match like.dtype() {
            DType::F64 => Moment::F64(flat.to_dtype(DType::F64)?.to_vec1()?),
            _ => Moment::F32(flat.to_dtype(DType::F32)?.to_vec1()?),
        })
    }
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

/// The scalars of one Adam step: gradient scale, learning rate, bias corrections.
#[derive(Debug, Clone, Copy)]
struct AdamStep {
    scale: f64,
    lr: f64,
    c1: f64,
    c2: f64,
}

/// One Adam step on host slices, for f32 and f64 parameters.
trait AdamFloat: candle_core::WithDType {
    fn adam(w: &mut [Self], g: &[Self], m: &mut [Self], v: &mut [Self], k: AdamStep);
}

macro_rules! adam_float {
    ($t:ty) => {
        impl AdamFloat for $t {
            fn adam(w: &mut [$t], g: &[$t], m: &mut [$t], v: &mut [$t], k: AdamStep) {
                crate::fused::isa::arch().dispatch(AdamLoop { w, g, m, v, k });
            }
        }

        impl pulp::WithSimd for AdamLoop<'_, $t> {
            type Output = ();
            // Inlined into `dispatch`'s function for the CPU's best instruction set, so the loop
            // is vectorised for it (16 lanes with AVX-512).
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                let AdamLoop { w, g, m, v, k } = self;
                let (b1, b2, eps) = (BETA1 as $t, BETA2 as $t, EPS as $t);
                // PyTorch's form: step lr / c1, denominator sqrt(v) / sqrt(c2) + eps (the
                // division by sqrt(c2) as a multiplication: equal up to rounding).
                let (scale, step, inv_sqrt_c2) = (k.scale as $t, (k.lr / k.c1) as $t, (1.0 / k.c2.sqrt()) as $t);
                for (((w, g), m), v) in w.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                    let g = g * scale;
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    *w -= step * *m / (v.sqrt() * inv_sqrt_c2 + eps);
                }
            }
        }
    };
}

/// One Adam step's slices, for [`pulp`]'s dispatch.
struct AdamLoop<'a, T> {
    w: &'a mut [T],
    g: &'a [T],
    m: &'a mut [T],
    v: &'a mut [T],
    k: AdamStep,
}

adam_float!(f32);
adam_float!(f64);

/// A parameter's gradient: a tensor (the stock path, and the tape's gradients) or a host
/// slice (the fused kernels').
#[derive(Debug, Clone, Copy)]
pub enum Grad<'a> {
    /// From candle.
    Tensor(&'a Tensor),
    /// f32 on the host, flattened.
    Host(&'a [f32]),
}

impl Grad<'_> {
    fn host<T: AdamFloat>(&self) -> Result<std::borrow::Cow<'_, [T]>> {
        match self {
            Grad::Tensor(g) => Ok(std::borrow::Cow::Owned(g.flatten_all()?.to_dtype(T::DTYPE)?.to_vec1::<T>()?)),
            Grad::Host(g) => Ok(std::borrow::Cow::Owned(g.iter().map(|v| T::from_f64(f64::from(*v))).collect())),
        }
    }

    /// Its squared L2 norm, summed in f64.
    fn squared_norm(&self) -> Result<f64> {
        Ok(match self {
            Grad::Tensor(g) => match g.dtype() {
                DType::F64 => g.flatten_all()?.to_vec1::<f64>()?.iter().map(|v| v * v).sum::<f64>(),
                _ => sum_of_squares(&g.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?),
            },
            Grad::Host(g) => sum_of_squares(g),
        })
    }
}

/// `sum g^2` in f64 with eight running sums, which the compiler vectorises; one running sum
/// waits on every add (timed: BENCHMARKS.md).
fn sum_of_squares(g: &[f32]) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = g.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().map(|v| f64::from(*v) * f64::from(*v)).sum();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += f64::from(*v) * f64::from(*v);
        }
    }
    acc.iter().sum::<f64>() + tail
}

fn adam_param<T: AdamFloat>(p: &Param, g: &[T], m: &mut [T], v: &mut [T], k: AdamStep) -> Result<()> {
    let t = p.var.as_tensor();
    let mut w = t.flatten_all()?.to_vec1::<T>()?;
    if g.len() != w.len() || m.len() != w.len() {
        return Err(CoreError::Kernel(format!("gradient of `{}` has the wrong size", p.name)));
    }
    T::adam(&mut w, g, m, v, k);
    p.var.set(&Tensor::from_vec(w, t.dims(), t.device())?)?;
    Ok(())
}

/// One Adam step on a host copy `w` of `p`'s weights, then `p` set from it.
fn adam_host(p: &Param, w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) -> Result<()> {
    if g.len() != w.len() || m.len() != w.len() {
        return Err(CoreError::Kernel(format!("gradient or host copy of `{}` has the wrong size", p.name)));
    }
    f32::adam(w, g, m, v, k);
    let t = p.var.as_tensor();
    p.var.set(&Tensor::from_slice(w, t.dims(), t.device())?)?;
    Ok(())
}

impl Moment {
    fn subnormals(&self) -> (usize, usize) {
        match self {
            Moment::F32(x) => (crate::float_mode::count_subnormals(x), x.len()),
            Moment::F64(x) => (x.iter().filter(|v| v.is_subnormal()).count(), x.len()),
        }
    }
}

impl Adam {
    /// Per parameter, its subnormal numbers and size: the weights (`weights <name>`, counted
    /// at f32) and both moments (`Adam m <name>`, `Adam v <name>`).
    pub fn subnormal_census(&self) -> Result<Vec<(String, usize, usize)>> {
        let mut out = Vec::new();
        for ((p, m), v) in self.params.iter().zip(&self.m).zip(&self.v) {
            let w = p.var.as_tensor().flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?;
            out.push((format!("weights {}", p.name), crate::float_mode::count_subnormals(&w), w.len()));
            let (sm, nm) = m.subnormals();
            out.push((format!("Adam m {}", p.name), sm, nm));
            let (sv, nv) = v.subnormals();
            out.push((format!("Adam v {}", p.name), sv, nv));
        }
        Ok(out)
    }

    /// Zero moments for `params`.
    pub fn new(params: Vec<Param>, lr: f64) -> Result<Self> {
        let m: Vec<Moment> = params.iter().map(|p| Moment::zeros(p.var.as_tensor())).collect();
        Ok(Adam { v: m.clone(), m, params, step: 0, lr })
    }

    /// The parameters it updates.
    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// One update with `grads` (same order as the parameters).
    pub fn apply(&mut self, grads: &[Tensor]) -> Result<()> {
        self.apply_scaled(grads, 1.0)
    }

    /// One update with `grads` multiplied by `scale` (the grad-norm clipping coefficient).
    pub fn apply_scaled(&mut self, grads: &[Tensor], scale: f64) -> Result<()> {
        let grads: Vec<Grad<'_>> = grads.iter().map(Grad::Tensor).collect();
        self.apply_grads(&grads, scale)
    }

    /// [`Adam::apply_scaled`] with gradients from either source; the parameters are updated
    /// in parallel on the caller's rayon threads.
    pub fn apply_grads(&mut self, grads: &[Grad<'_>], scale: f64) -> Result<()> {
        self.apply_host(grads, scale, &mut [])
    }

    /// [`Adam::apply_grads`] where the first `host.len()` parameters (f32) also have a host
    /// copy: it is updated in place and the parameter set from it, so the two stay equal.
    pub fn apply_host(&mut self, grads: &[Grad<'_>], scale: f64, host: &mut [Vec<f32>]) -> Result<()> {
        if grads.len() != self.params.len() || host.len() > self.params.len() {
            return Err(CoreError::Kernel(format!(
                "{} gradients and {} host copies for {} parameters",
                grads.len(),
                host.len(),
                self.params.len()
            )));
        }
        self.step += 1;
        let t = self.step as i32;
        let k = AdamStep { scale, lr: self.lr, c1: 1.0 - BETA1.powi(t), c2: 1.0 - BETA2.powi(t) };
        let mut copies: Vec<Option<&mut Vec<f32>>> = host.iter_mut().map(Some).collect();
        copies.resize_with(self.params.len(), || None);
        self.params
            .par_iter()
            .zip(self.m.par_iter_mut())
            .zip(self.v.par_iter_mut())
            .zip(grads.par_iter())
            .zip(copies.par_iter_mut())
            .map(|((((p, m), v), g), copy)| match (m, v, copy) {
                (Moment::F32(m), Moment::F32(v), Some(w)) => match g {
                    Grad::Host(g) => adam_host(p, w, g, m, v, k),
                    Grad::Tensor(_) => adam_host(p, w, &g.host::<f32>()?, m, v, k),
                },
                (Moment::F64(m), Moment::F64(v), None) => adam_param::<f64>(p, &g.host::<f64>()?, m, v, k),
                (Moment::F32(m), Moment::F32(v), None) => match g {
                    Grad::Host(g) => adam_param::<f32>(p, g, m, v, k),
                    Grad::Tensor(_) => adam_param::<f32>(p, &g.host::<f32>()?, m, v, k),
                },
                _ => Err(CoreError::Kernel(format!("optimizer state of `{}` has mixed precision", p.name))),
            })
            .collect()
    }

    /// The moments as named tensors (`{prefix}.{param}.m` and `.v`).
    pub fn state(&self, prefix: &str) -> Result<Vec<(String, Tensor)>> {
        let mut out = Vec::new();
        for (j, p) in self.params.iter().enumerate() {
            let like = p.var.as_tensor();
            out.push((format!("{prefix}.{}.m", p.name), self.m[j].to_tensor(like)?));
            out.push((format!("{prefix}.{}.v", p.name), self.v[j].to_tensor(like)?));
        }
        Ok(out)
    }

    /// Restores the moments from named tensors written by [`Adam::state`].
    pub fn load_state(&mut self, prefix: &str, get: &dyn Fn(&str) -> Result<Tensor>) -> Result<()> {
        for j in 0..self.params.len() {
            let name = &self.params[j].name;
            let like = self.params[j].var.as_tensor();
            let m = get(&format!("{prefix}.{name}.m"))?;
            let v = get(&format!("{prefix}.{name}.v"))?;
            if m.dims() != like.dims() || v.dims() != like.dims() {
                return Err(CoreError::Checkpoint(format!(
                    "tensor `{prefix}.{name}.m` or `.v`: optimizer state of the wrong shape"
                )));
            }
            self.m[j] = Moment::from_tensor(&m, like)?;
            self.v[j] = Moment::from_tensor(&v, like)?;
        }
        Ok(())
    }
}

/// Gradients of `loss` for `params` (zeros where a parameter got none).
pub fn gradients(loss: &Tensor, params: &[Param]) -> Result<Vec<Tensor>> {
    let store = loss.backward()?;
    params
        .iter()
        .map(|p| match store.get(p.var.as_tensor()) {
            Some(g) => Ok(g.clone()),
            None => Ok(p.var.as_tensor().zeros_like()?),
        })
        .collect()
}

/// The global L2 norm of `grads` (summed on the host in f64).
pub fn global_norm(grads: &[Tensor]) -> Result<f64> {
    let grads: Vec<Grad<'_>> = grads.iter().map(Grad::Tensor).collect();
    global_norm_of(&grads)
}

/// [`global_norm`] of gradients from either source.
pub fn global_norm_of(grads: &[Grad<'_>]) -> Result<f64> {
    let mut sq = 0.0f64;
    for g in grads {
        sq += g.squared_norm()?;
    }
    Ok(sq.sqrt())
}

/// The factor PyTorch's `clip_grad_norm_` scales gradients of global norm `norm` by: at most 1,
/// `max_norm / (norm + 1e-6)` above the limit.
pub fn clip_coefficient(norm: f64, max_norm: f64) -> f64 {
    (max_norm / (norm + 1e-6)).min(1.0)
}

/// Scales `grads` so their global L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`, with its 1e-6 guard). Returns the norm before clipping.
pub fn clip_global_norm(grads: &mut [Tensor], max_norm: f64) -> Result<f64> {
    let norm = global_norm(grads)?;
    let coef = clip_coefficient(norm, max_norm);
    if coef < 1.0 {
        for g in grads.iter_mut() {
            *g = (&*g * coef)?;
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn t(v: &[f64]) -> Tensor {
        Tensor::new(v, &Device::Cpu).unwrap()
    }

    #[test]
    fn adam_matches_pytorch_first_steps() {
        // torch.optim.Adam([p], lr=0.1) on p = [1.0, -2.0] with grads [0.5, -1.0] then [0.1, 0.2]:
        // step 1 moves each coordinate by lr * sign(g) = [0.9, -1.9]; step 2 (by hand):
        // m = [0.095, -0.07], v = [0.00025985, 0.00103996]; mhat = m / 0.19, vhat = v / 0.001999.
        let var = Var::from_tensor(&t(&[1.0, -2.0])).unwrap();
        let mut opt = Adam::new(vec![Param { name: "p".into(), var: var.clone() }], 0.1).unwrap();
        opt.apply(&[t(&[0.5, -1.0])]).unwrap();
        let p1 = var.as_tensor().to_vec1::<f64>().unwrap();
        assert!((p1[0] - 0.9).abs() < 1e-6 && (p1[1] + 1.9).abs() < 1e-6);
        opt.apply(&[t(&[0.1, 0.2])]).unwrap();
        let p2 = var.as_tensor().to_vec1::<f64>().unwrap();
        let step = |m: f64, v: f64| 0.1 * (m / 0.19) / ((v / 0.001999).sqrt() + 1e-8);
        let m = [0.9 * 0.05 + 0.1 * 0.1, 0.9 * -0.1 + 0.1 * 0.2];
        let v = [0.999 * 0.00025 + 0.001 * 0.01, 0.999 * 0.001 + 0.001 * 0.04];
        assert!((p2[0] - (p1[0] - step(m[0], v[0]))).abs() < 1e-9);
        assert!((p2[1] - (p1[1] - step(m[1], v[1]))).abs() < 1e-9);
    }

    #[test]
    fn grad_norm_clip_scales_to_the_limit() {
        let mut g = vec![t(&[3.0]), t(&[4.0])];
        let n = clip_global_norm(&mut g, 1.0).unwrap();
        assert!((n - 5.0).abs() < 1e-12);
        let a = g[0].to_vec1::<f64>().unwrap()[0];
        let b = g[1].to_vec1::<f64>().unwrap()[0];
        assert!(((a * a + b * b).sqrt() - 1.0).abs() < 1e-6);
        let mut small = vec![t(&[0.3])];
        clip_global_norm(&mut small, 1.0).unwrap();
        assert_eq!(small[0].to_vec1::<f64>().unwrap()[0], 0.3);
    }
}
