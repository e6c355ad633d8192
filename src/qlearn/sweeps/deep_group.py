"""Many deep trainers, one compiled program: a sweep's configs that differ only in run-time
hyperparameters (DQN's learning rate, γ, τ, ε schedule; PQN's also λ) run as seeds of one chunk.

The jitted deep driver builds its agent inside the program from one set of run-time values per
seed (``qlearn.train.deep.setup``), so trainers with one
:meth:`~qlearn.train.deep.trainer.DeepTrainer.group_key` — the same program, env, length, chunking and
progress — can run together: their carries (params, optimiser states, replay buffers, env
states), run keys and values are laid end to end along the seed axis, one chunk runs, and each
trainer books its slice (:meth:`~qlearn.train.deep.trainer.DeepTrainer.absorb_chunk`) as if it had run
alone. A seed's numbers do not depend on how many seeds share the program (the driver runs them
in turn, ``lax.map``), so with ``seeds`` ≥ 2 config c's seed k is bit for bit seed k of
``qlearn.train(..., seeds=seeds, seed=seed)`` of config c. With ``seeds=1`` a run alone compiles
without the seed axis, and its numbers differ from the grouped ones in the last bits.
"""

from __future__ import annotations

import time as _time
from typing import Any

import jax
import numpy as np

from qlearn.errors import QLearnError


def _concat(trees: list) -> Any:
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs], axis=0), *trees)


class DeepGroup:
    """Deep trainers with one ``group_key`` (the caller groups them by it), advanced together one
    chunk at a time; ``describe(i)`` names member i in an error."""

    def __init__(self, members: list, describe=None) -> None:
        from qlearn.train.deep.driver import cached_jax_driver

        keys = {m.group_key() for m in members}
        if len(keys) != 1 or None in keys:
            raise ValueError("DeepGroup members must share one group key (not None)")
        self.members = members
        self.sizes = [m.seeds for m in members]
        self.K = int(sum(self.sizes))
        self.describe = describe or (lambda i: f"member {i}")
        first = members[0]
        _, self._run = cached_jax_driver(first.algo, first.config, first.env, first.total_vec_steps * first.num_envs,
                                         self.K == 1, self.K)
        self.run_keys = _concat([m.run_keys for m in members])
        self.values = _concat([m.values for m in members])

    @property
    def done(self) -> bool:
        return all(m.done for m in self.members)

    def run_chunk(self) -> float:
        """Advance every member by one chunk; returns the chunk's wall-clock seconds."""
        first = self.members[0]
        length = first.next_chunk_length()
        start = _time.perf_counter()
        # The carries are joined and split on the host, one transfer each way per chunk (a memory
        # copy on a CPU): joining and slicing device arrays leaf by leaf compiled a small program
        # per leaf's shape, and as jitted programs the two cost 22 s of compilation on CartPole.
        carry = _concat([m.carry for m in self.members])
        carry, summary = self._run(carry, self.run_keys, self.values, first.chunk_index, first.vec_step, length)
        carry, summary = jax.device_get((carry, summary))
        elapsed = _time.perf_counter() - start
        offset = 0
        for i, (m, k) in enumerate(zip(self.members, self.sizes)):
            part = slice(offset, offset + k)
            offset += k
            try:  # each member is charged its share of the chunk's time (by seeds)
                m.absorb_chunk(jax.tree.map(lambda x: x[part], carry), jax.tree.map(lambda x: x[part], summary),
                               length, elapsed * k / self.K)
            except QLearnError as e:
                raise QLearnError(f"sweep config {self.describe(i)}: {e}") from None
        return elapsed
