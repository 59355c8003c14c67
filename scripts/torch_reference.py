"""The PyTorch baseline of the learner's minibatch update: what `scripts/bench-vs-torch.sh` times.

It measures, per case and thread count, the median wall time of one PPO minibatch update of a
recurrent actor and critic, written the plain PyTorch way:

* both nets are Linear -> tanh -> LSTM -> Linear, batch first, over the whole window;
* the actor's loss is the clipped surrogate (clip 0.2) minus 0.01 times the policy's entropy,
  for a Gaussian policy with a state-independent log standard deviation (the continuous cases)
  or a categorical one (the navigation case);
* the critic's loss is the mean squared error to the returns;
* each loss is backpropagated, its net's gradients are clipped to a global norm of 1.0 and one
  Adam step is taken (learning rate 3e-4 in the continuous cases, 5e-3 in navigation).

The three cases and their shapes (sequences x steps, actor and critic hidden widths):

    continuous_32x20_h64_128   observation 32, 4 actions, critic sees observation and action
    continuous_64x40_h64_128   the same with twice the sequences and twice the steps
    navigation_1500x3_h128     observation 18, 5 discrete actions, critic sees the observation

Inputs are synthetic and drawn after the nets from `torch.manual_seed(0)`: standard normal
observations, advantages and returns; in the continuous cases standard normal actions and old
log-probabilities of a standard normal minus 4, in navigation uniform action indices and old
log-probabilities of -1.6 throughout. Each timing is the median of 50 updates after 10 warm-up
ones. One line per case and thread count:

    torch VERSION NAME threads=N median_ms=X

The learner's counterpart is `macrpo bench --torch-cases` (the same cases through the learner's
own code, `core/src/bench.rs`); `scripts/bench-vs-torch.sh` runs both on the same machine in
alternating rounds. `--losses` prints instead the policy and value loss of each case's first
update, so that the maths of a change here, or of the Rust side, can be checked against it.

torch is not a project dependency: install it in a separate venv, for example
`python3 -m venv ../torch-venv && ../torch-venv/bin/pip install torch`, and run this file with
that venv's python:

    python scripts/torch_reference.py [--threads 1,2] [--losses]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

LOG_2PI = math.log(2.0 * math.pi)
CLIP = 0.2
ENTROPY_COEF = 0.01
MAX_GRAD_NORM = 1.0
WARMUP = 10
RUNS = 50
SEED = 0


class RecurrentNet(nn.Module):  # type: ignore[misc] # nn.Module is Any: the venv has no torch
    """Linear -> tanh -> LSTM -> Linear over `(batch, steps, features)` inputs.

    The parameter names (`fc`, `lstm.*_l0`, `out`) are those of the learner's checkpoints.
    """

    def __init__(self, n_in: int, hidden: int, n_out: int) -> None:
        super().__init__()
        self.fc = nn.Linear(n_in, hidden)
        self.lstm = nn.LSTM(hidden, hidden, batch_first=True)
        self.out = nn.Linear(hidden, n_out)

    def forward(self, x: Tensor) -> Tensor:
        """The output at every step of every sequence, `(batch, steps, n_out)`."""
        hidden, _ = self.lstm(torch.tanh(self.fc(x)))
        out: Tensor = self.out(hidden)
        return out


@dataclass
class Batch:
    """One minibatch of windows, every tensor `(batch, steps, ...)`."""

    obs: Tensor
    actions: Tensor
    old_log_prob: Tensor
    advantages: Tensor
    returns: Tensor


def clipped_surrogate(log_prob: Tensor, batch: Batch) -> Tensor:
    """PPO's clipped surrogate objective, negated to be minimized."""
    ratio = (log_prob - batch.old_log_prob).exp()
    unclipped = ratio * batch.advantages
    clipped = ratio.clamp(1.0 - CLIP, 1.0 + CLIP) * batch.advantages
    return -torch.min(unclipped, clipped).mean()


def gaussian_log_prob(actions: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """Log density of `actions` under a diagonal Gaussian, summed over the action dimensions."""
    z = (actions - mean) / log_std.exp()
    return (-0.5 * z * z - log_std - 0.5 * LOG_2PI).sum(-1)


def gaussian_entropy(log_std: Tensor) -> Tensor:
    """Entropy of a diagonal Gaussian with the given log standard deviations."""
    return (0.5 + 0.5 * LOG_2PI + log_std).sum()


def value_mse(values: Tensor, returns: Tensor) -> Tensor:
    """Mean squared error of the critic's `(batch, steps, 1)` values to the returns."""
    return ((values.squeeze(-1) - returns) ** 2).mean()


def apply_gradient(loss: Tensor, params: list[nn.Parameter], optimizer: torch.optim.Optimizer) -> None:
    """Backpropagates `loss`, clips the gradients of `params` to the global norm and steps."""
    optimizer.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(params, MAX_GRAD_NORM)
    optimizer.step()


class Case:
    """An actor, a critic, their Adam optimizers and the minibatch they are updated on."""

    def __init__(self, actor: RecurrentNet, critic: RecurrentNet, batch: Batch, lr: float) -> None:
        self.actor = actor
        self.critic = critic
        self.batch = batch
        self.actor_optimizer = torch.optim.Adam(self.actor_params(), lr=lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=lr)

    def actor_params(self) -> list[nn.Parameter]:
        """Everything the actor's optimizer steps and its gradient clip covers."""
        return list(self.actor.parameters())

    def policy_loss(self) -> Tensor:
        """The actor's loss: clipped surrogate minus the entropy bonus."""
        raise NotImplementedError

    def critic_input(self) -> Tensor:
        """What the critic sees at each step."""
        return self.batch.obs

    def update(self) -> tuple[Tensor, Tensor]:
        """One minibatch update of both nets; returns the policy and value losses before it."""
        policy_loss = self.policy_loss()
        apply_gradient(policy_loss, self.actor_params(), self.actor_optimizer)
        value_loss = value_mse(self.critic(self.critic_input()), self.batch.returns)
        apply_gradient(value_loss, list(self.critic.parameters()), self.critic_optimizer)
        return policy_loss.detach(), value_loss.detach()


class ContinuousCase(Case):
    """Gaussian policy with a learned, state-independent log standard deviation."""

    def __init__(self, actor: RecurrentNet, critic: RecurrentNet, batch: Batch, lr: float) -> None:
        self.log_std = nn.Parameter(torch.zeros(batch.actions.shape[-1]))
        super().__init__(actor, critic, batch, lr)

    def actor_params(self) -> list[nn.Parameter]:
        """The actor's weights and the log standard deviation."""
        return [*self.actor.parameters(), self.log_std]

    def policy_loss(self) -> Tensor:
        """Clipped surrogate of the Gaussian log-likelihood minus its entropy bonus."""
        mean = self.actor(self.batch.obs)
        log_prob = gaussian_log_prob(self.batch.actions, mean, self.log_std)
        return clipped_surrogate(log_prob, self.batch) - ENTROPY_COEF * gaussian_entropy(self.log_std)

    def critic_input(self) -> Tensor:
        """The observation and the action taken, side by side."""
        return torch.cat([self.batch.obs, self.batch.actions], -1)


class CategoricalCase(Case):
    """Categorical policy over the actor's logits."""

    def policy_loss(self) -> Tensor:
        """Clipped surrogate of the categorical log-likelihood minus its mean entropy bonus."""
        dist = torch.distributions.Categorical(logits=self.actor(self.batch.obs))
        log_prob = dist.log_prob(self.batch.actions)
        return clipped_surrogate(log_prob, self.batch) - ENTROPY_COEF * dist.entropy().mean()


def continuous_case(batch: int, steps: int, obs: int = 32, act: int = 4, actor_hidden: int = 64,
                    critic_hidden: int = 128, lr: float = 3e-4) -> ContinuousCase:
    """A continuous-action case; nets first, then the inputs, from the current random state."""
    actor = RecurrentNet(obs, actor_hidden, act)
    critic = RecurrentNet(obs + act, critic_hidden, 1)
    data = Batch(
        obs=torch.randn(batch, steps, obs),
        actions=torch.randn(batch, steps, act),
        old_log_prob=torch.randn(batch, steps) - 4.0,
        advantages=torch.randn(batch, steps),
        returns=torch.randn(batch, steps),
    )
    return ContinuousCase(actor, critic, data, lr)


def navigation_case(batch: int = 1500, steps: int = 3, obs: int = 18, n_actions: int = 5,
                    hidden: int = 128, lr: float = 5e-3) -> CategoricalCase:
    """The navigation case; nets first, then the inputs, from the current random state."""
    actor = RecurrentNet(obs, hidden, n_actions)
    critic = RecurrentNet(obs, hidden, 1)
    data = Batch(
        obs=torch.randn(batch, steps, obs),
        actions=torch.randint(0, n_actions, (batch, steps)),
        old_log_prob=torch.full((batch, steps), -1.6),
        advantages=torch.randn(batch, steps),
        returns=torch.randn(batch, steps),
    )
    return CategoricalCase(actor, critic, data, lr)


CASES: dict[str, Callable[[], Case]] = {
    "continuous_32x20_h64_128": lambda: continuous_case(32, 20),
    "continuous_64x40_h64_128": lambda: continuous_case(64, 40),
    "navigation_1500x3_h128": navigation_case,
}


def build(name: str) -> Case:
    """The named case, built from `torch.manual_seed(SEED)`."""
    torch.manual_seed(SEED)
    return CASES[name]()


def median_ms(update: Callable[[], object], warmup: int = WARMUP, runs: int = RUNS) -> float:
    """Median milliseconds of `update` over `runs` calls after `warmup` untimed ones."""
    for _ in range(warmup):
        update()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        update()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def print_timings(threads: Sequence[int]) -> None:
    """One `median_ms` line per thread count and case."""
    for n in threads:
        torch.set_num_threads(n)
        for name in CASES:
            ms = median_ms(build(name).update)
            print(f"torch {torch.__version__} {name} threads={n} median_ms={ms:.2f}", flush=True)


def print_losses() -> None:
    """Each case's policy and value loss of its first update, on one thread."""
    torch.set_num_threads(1)
    for name in CASES:
        policy_loss, value_loss = build(name).update()
        print(f"torch {torch.__version__} {name} policy_loss={policy_loss.item():.9g} "
              f"value_loss={value_loss.item():.9g}", flush=True)


def parse_threads(text: str) -> list[int]:
    """`1,2` -> [1, 2]."""
    return [int(part) for part in text.split(",")]


def main() -> None:
    """Command line: timings (default) or first-update losses."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--threads", type=parse_threads, default=[1, 2],
                        help="comma-separated thread counts to time (default 1,2)")
    parser.add_argument("--losses", action="store_true",
                        help="print each case's first-update policy and value loss instead of timing")
    args = parser.parse_args()
    if args.losses:
        print_losses()
    else:
        print_timings(args.threads)


if __name__ == "__main__":
    main()
