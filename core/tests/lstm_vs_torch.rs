//! The LSTM against `torch.nn.LSTM`: outputs, final states and every gradient.
//!
//! Expected numbers: `tests/data/torch_lstm_fixture.json`, written by
//! `tests/data/make_torch_lstm_fixture.py` (PyTorch 2.15, seed 7, gate order i, f, g, o; loss
//! `sum(y * w) + sum(h_n) + 2 sum(c_n)` with `w = [1, -2, 0.5, 3]`).
#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of a test crate panic on failure by design

use candle_core::{DType, Device, Tensor, Var};
use macrpo_core::nn::{Lstm, LstmState};
use serde_json::Value;

fn tensor(v: &Value, dev: &Device) -> Tensor {
    fn flat(v: &Value, out: &mut Vec<f64>, shape: &mut Vec<usize>, depth: usize) {
        match v {
            Value::Array(a) => {
                if shape.len() == depth {
                    shape.push(a.len());
                }
                a.iter().for_each(|x| flat(x, out, shape, depth + 1));
            }
            Value::Number(n) => out.push(n.as_f64().unwrap()),
            _ => panic!("not a number"),
        }
    }
    let (mut data, mut shape) = (Vec::new(), Vec::new());
    flat(v, &mut data, &mut shape, 0);
    Tensor::from_vec(data, shape, dev).unwrap()
}

fn assert_close(name: &str, got: &Tensor, want: &Tensor, tol: f64) {
    assert_eq!(got.dims(), want.dims(), "{name} shape");
    let diff = (got - want).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f64>().unwrap();
    assert!(diff < tol, "{name}: max abs difference {diff}");
}

#[test]
fn outputs_and_gradients_match_pytorch() {
    let dev = Device::Cpu;
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/torch_lstm_fixture.json")).unwrap();
    let f: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(f["gate_order"], "i,f,g,o");
    let lstm = Lstm::from_tensors(
        &tensor(&f["weight_ih"], &dev),
        &tensor(&f["weight_hh"], &dev),
        &tensor(&f["bias_ih"], &dev),
        &tensor(&f["bias_hh"], &dev),
    )
    .unwrap();
    let x = Var::from_tensor(&tensor(&f["x"], &dev)).unwrap();
    let h0 = Var::from_tensor(&tensor(&f["h0"], &dev)).unwrap();
    let c0 = Var::from_tensor(&tensor(&f["c0"], &dev)).unwrap();
    let t_len = f["seq_len"].as_u64().unwrap() as usize;
    let xs: Vec<Tensor> = (0..t_len).map(|t| x.as_tensor().narrow(1, t, 1).unwrap().squeeze(1).unwrap()).collect();
    let state = LstmState { h: h0.as_tensor().clone(), c: c0.as_tensor().clone() };
    let (hs, last) = lstm.sequence(&xs, &state).unwrap();
    let y = Tensor::stack(&hs, 1).unwrap();
    assert_close("y", &y, &tensor(&f["y"], &dev), 1e-6);
    assert_close("h_n", &last.h, &tensor(&f["h_n"], &dev), 1e-6);
    assert_close("c_n", &last.c, &tensor(&f["c_n"], &dev), 1e-6);
    let w = tensor(&f["loss_weights_on_outputs"], &dev);
    let loss = ((y.broadcast_mul(&w).unwrap().sum_all().unwrap() + last.h.sum_all().unwrap()).unwrap()
        + (last.c.sum_all().unwrap() * 2.0).unwrap())
    .unwrap();
    let want_loss = f["loss"].as_f64().unwrap();
    assert!((loss.to_scalar::<f64>().unwrap() - want_loss).abs() < 1e-5);
    let g = loss.backward().unwrap();
    for (name, var) in [
        ("grad_weight_ih", &lstm.weight_ih),
        ("grad_weight_hh", &lstm.weight_hh),
        ("grad_bias_ih", &lstm.bias_ih),
        ("grad_bias_hh", &lstm.bias_hh),
        ("grad_x", &x),
        ("grad_h0", &h0),
        ("grad_c0", &c0),
    ] {
        let got = g.get(var.as_tensor()).unwrap_or_else(|| panic!("no gradient for {name}"));
        assert_close(name, got, &tensor(&f[name], &dev), 1e-5);
    }
    assert_eq!(lstm.weight_ih.dtype(), DType::F64);
}
