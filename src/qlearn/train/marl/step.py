"""One learner step of the ``marl`` family, shared by its jitted driver (``marl``) and its host
loop (``marl.host``), which import it and not each other."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from qlearn.agents.marl.learner import Batch, LearnerState, MarlLearner, Problem
from qlearn.replay import uniform


def example_item(problem: Problem) -> Batch:
    n, d, s = problem.n_agents, problem.obs_dim, problem.state_dim
    z = jnp.zeros
    return Batch(z((n, d)), z((s,)), z((n,), jnp.int32), z(()), z(()), z((n, d)), z((s,)))


def train_step(learner: MarlLearner, ls: LearnerState, buffer, key, step):
    """A gradient step on a replayed minibatch when one is due; then the target copy if due.
    Shared by the jitted driver and the host loop."""
    c = learner.config
    clock = (step >= c.learning_starts) & (step % c.train_freq == 0)
    due = clock & uniform.can_sample(buffer, c.batch_size)

    def learn(ls):
        batch = uniform.gather(buffer, uniform.sample_indices(buffer, key, c.batch_size))
        return learner.update(ls, batch)

    zero = {"loss": jnp.zeros(()), "q_tot_mean": jnp.zeros(())}
    skip = lambda ls: (ls, zero)  # noqa: E731
    if learner.recurrent:
        # the env-step clock is every seed's (step is not vmapped), so this cond stays a branch
        # under vmap and a gradient step on whole episodes is computed only when one is due
        ls, metrics = jax.lax.cond(clock, lambda ls: jax.lax.cond(due, learn, skip, ls), skip, ls)
    else:
        ls, metrics = jax.lax.cond(due, learn, skip, ls)
    return learner.sync_target(ls, step), metrics, due
