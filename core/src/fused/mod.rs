//! Fused CPU kernels for the actor's and critic's `Linear -> tanh -> LSTM -> Linear` net (and
//! its feed-forward variant): a forward over a batch of training windows that keeps what its
//! backward needs, the backward through time written by hand, and an allocation-free single
//! step for rollout inference.
//!
//! Why by hand: candle's stock ops run this workload several times slower than PyTorch
//! (BENCHMARKS.md has the figures) because every gate, slice and activation is a separate
//! tensor op with its own allocation and pass over memory. Here every time step is one `gemm` call for the
//! recurrent product (the input products of all steps are one call up front), the gate
//! activations and the cell update are one vectorised pass, and the weight gradients of all
//! steps are one `gemm` call each. The batch is cut into one chunk per rayon thread; chunks
//! run in parallel and their gradients are summed in chunk order, so a run is reproducible for
//! a given thread count.
//!
//! The stock candle path ([`crate::nn::Net::window`]) stays the reference: tests check the
//! outputs and gradients of the two agree.
//!
//! Layouts are row-major. The window batch, the outputs and their gradients are batch-major
//! (the row of sequence `b` at window step `t` is `b * L + t`, the stock path's order); inside a
//! chunk everything is time-major, so each step's rows are contiguous and the state a step
//! leaves is where the next step reads it (see `ChunkCache`, in `window.rs`).
//!
//! The code: `host_net.rs` (the host copy of a net's weights and the transposes derived from
//! them), `cell.rs` (the LSTM cell passes on one row and the choice of their implementation),
//! `step.rs` (one-step inference), `window.rs` (the training windows' forward and backward);
//! [`gemm`] (the checked matrix product), [`math`] and [`simd`] (the portable and the AVX-512 or
//! AVX2 elementwise maths), [`isa`] (which of them the process runs, `MACRPO_ISA`) and
//! [`objective`] (eq. 7 and 8 with their gradients, on the host).

pub mod gemm;
pub mod isa;
pub mod math;
pub mod objective;
#[cfg(target_arch = "x86_64")]
pub mod simd;

mod cell;
mod host_net;

/// The instruction set of the fused kernels' cell passes in this process ([`isa::selected`]),
/// for reports: `"avx512"`, `"avx2"` or `"portable"`, or the error when `MACRPO_ISA` is
/// unusable. `gemm` chooses its own kernels from the CPU. Speeds, and the rounding of a run,
/// differ between them (BENCHMARKS.md, "Instruction sets").
pub fn vector_isa() -> crate::Result<&'static str> {
    isa::selected().map(isa::InstructionSet::name)
}
mod step;
mod window;

pub use host_net::HostNet;
pub use step::StepScratch;
pub use window::{Gradients, Pass, WindowBatch, WindowCache};
