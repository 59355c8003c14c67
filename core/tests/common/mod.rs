//! Helpers shared by the core's integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)] // test helpers panic on failure by design

use candle_core::Tensor;
use macrpo_core::nn::Param;
use macrpo_core::ppo::Learner;

/// Compares `analytic` gradients of `params` with central finite differences of `loss_of`
/// (step 1e-6) at the first, middle and last coordinate of every parameter tensor.
pub fn check(loss_of: &dyn Fn(&Learner) -> f64, learner: &Learner, params: &[Param], analytic: &[Tensor]) {
    let eps = 1e-6;
    let mut checked = 0;
    for (p, g) in params.iter().zip(analytic) {
        let base = p.var.as_tensor().flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let grad = g.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        // A few coordinates of every parameter tensor.
        for j in [0, base.len() / 2, base.len() - 1] {
            let set = |v: f64| {
                let mut b = base.clone();
                b[j] = v;
                p.var.set(&Tensor::from_vec(b, p.var.as_tensor().dims(), p.var.device()).unwrap()).unwrap();
            };
            set(base[j] + eps);
            let up = loss_of(learner);
            set(base[j] - eps);
            let down = loss_of(learner);
            set(base[j]);
            let numeric = (up - down) / (2.0 * eps);
            let tol = 1e-6 + 1e-4 * numeric.abs().max(grad[j].abs());
            assert!((numeric - grad[j]).abs() < tol, "{}[{j}]: analytic {} numeric {numeric}", p.name, grad[j]);
            checked += 1;
        }
    }
    assert!(checked >= 3 * params.len());
}

pub mod relay;
