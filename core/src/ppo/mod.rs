//! The PPO update: minibatches of windows, the clipped surrogate with entropy bonus (eq. 7),
//! the value loss (eq. 8), global grad-norm clipping and Adam, separately for actor and critic.
//!
//! In six files, to read top to bottom: `optimizer.rs` (Adam, gradient norms and clipping),
//! `losses.rs` (eq. 7 and eq. 8), `diagnostics.rs` (what an update reports: a minibatch's
//! gradients and the actors' statistics, an update's means, the critic's explained variance),
//! `batching.rs` (a minibatch's windows gathered from the rollout, the minibatch cut, advantage
//! normalisation), `learner.rs` (the [`Learner`]: one minibatch on the stock ops, and the
//! update loop) and `fused_step.rs` (one minibatch on the fused kernels). Everything public is
//! re-exported here.

mod batching;
mod diagnostics;
mod fused_step;
mod learner;
mod losses;
mod optimizer;

pub use batching::Batch;
pub use diagnostics::{ActorStats, MinibatchGradients, UpdateStats, explained_variance};
pub use learner::{Learner, UpdateSession};
pub use losses::{eq7_actor_loss, eq8_critic_loss};
pub use optimizer::{Adam, Grad, clip_coefficient, clip_global_norm, global_norm, global_norm_of, gradients};
