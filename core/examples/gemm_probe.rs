#![allow(clippy::unwrap_used)]
use macrpo_core::fused::gemm::{MatMut, MatRef, matmul};
use std::time::Instant;
fn main() {
    let cases: &[(&str, usize, usize, usize, bool)] = &[
        ("ih fwd 4500x512x128", 4500, 512, 128, false),
        ("hh step 1500x512x128 strided", 1500, 512, 128, false),
        ("wgrad 512x128x4500 (lhs^T)", 512, 128, 4500, true),
        ("dz 4500x128x512", 4500, 128, 512, false),
        ("small step 32x512x128", 32, 512, 128, false),
        ("small step 32x256x64", 32, 256, 64, false),
    ];
    for &(name, m, n, k, lt) in cases {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut d = vec![0.0f32; m * n];
        let reps = (2e9 / (2.0 * (m * n * k) as f64)).max(10.0) as usize;
        let t = Instant::now();
        for _ in 0..reps {
            let lhs = if lt { MatRef::new(&a, k, m).t() } else { MatRef::new(&a, m, k) };
            matmul(MatMut::new(&mut d, m, n), lhs, MatRef::new(&b, n, k).t(), true).unwrap();
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        println!("{name}: {:.1} us, {:.1} GFLOP/s", s * 1e6, 2.0 * (m * n * k) as f64 / s / 1e9);
        let t = Instant::now();
        for _ in 0..reps {
            let lhs = if lt { MatRef::new(&a, k, m).t() } else { MatRef::new(&a, m, k) };
            matmul(MatMut::new(&mut d, m, n), lhs, MatRef::new(&b, k, n), true).unwrap();
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        println!("   rhs row-major: {:.1} us, {:.1} GFLOP/s", s * 1e6, 2.0 * (m * n * k) as f64 / s / 1e9);
    }
}
#[allow(dead_code)]
fn layout_probe() {}
