"""Many deep trainers on the Gymnasium host loop, one vector env: a sweep's configs that differ
only in run-time hyperparameters (DQN's learning rate, γ, τ, ε schedule...) step together.

The host loop makes one jitted call per vector step for all of a trainer's seeds, and on small
networks that call's fixed cost is most of a step. Trainers with one
:meth:`~qlearn.train.deep.trainer.DeepTrainer.group_key` (it starts with ``"host"``) share one
:class:`~qlearn.train.deep.host.HostDriver` here: its vector env holds every member's envs end to end,
each reset with the seeds its own run gives it (member m's env j gets ``seed_m + j``, as
Gymnasium seeds a vector env from one int), and its programs see the members' seeds as one seed
axis with each seed's run-time values and run key. Each chunk the members' carries (agent
states, observations, episodes in progress) are laid end to end, one chunk runs, and every
member books its slice (``absorb_chunk``) and the slice of the action log that belongs to its
envs, so its own checkpoint resumes it as if it had run alone (its resume replays that log). A
group built from members that already ran (a resumed sweep) replays their logs into its own
fresh vector env first.
"""

from __future__ import annotations

import time as _time
from typing import Any

import jax
import numpy as np

from qlearn.errors import QLearnError


def _concat(trees: list) -> Any:
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs], axis=0), *trees)


class HostGroup:
    """Host-loop deep trainers with one ``group_key`` (the caller groups them by it), advanced
    together one chunk at a time; ``describe(i)`` names member i in an error."""

    def __init__(self, members: list, describe=None) -> None:
        from qlearn.train.deep.host import HostDriver

        keys = {m.group_key() for m in members}
        if len(keys) != 1 or None in keys or next(iter(keys))[0] != "host":
            raise ValueError("HostGroup members must share one host-loop group key")
        self.members = members
        self.sizes = [m.seeds for m in members]
        self.K = int(sum(self.sizes))
        self.describe = describe or (lambda i: f"member {i}")
        first = members[0]
        E = first.num_envs
        env_seeds = [m.seed + j for m in members for j in range(m.seeds * E)]
        build, key = first.host_program
        self.driver = HostDriver(first.agent, build, first.env, self.K, E, first.seed, key, env_seeds=env_seeds)
        self.driver.reset()
        self.run_keys = _concat([m.run_keys for m in members])
        self.values = _concat([m.values for m in members])
        log = np.concatenate([m.host.action_log() for m in members], axis=1)
        if len(log):  # members that already ran: put the group's envs where theirs are
            carry = self._carry()
            self.driver.replay(carry, log, carry.obs)

    @property
    def done(self) -> bool:
        return all(m.done for m in self.members)

    def _carry(self):
        from qlearn.train.deep.host import HostCarry

        cs = [m.carry for m in self.members]
        return HostCarry(_concat([c.agent for c in cs]), np.concatenate([c.obs for c in cs]),
                         np.concatenate([c.episode_return for c in cs]),
                         np.concatenate([c.episode_length for c in cs]))

    def run_chunk(self) -> float:
        """Advance every member by one chunk; returns the chunk's wall-clock seconds."""
        from qlearn.train.deep.host import HostCarry

        first = self.members[0]
        length = first.next_chunk_length()
        start = _time.perf_counter()
        carry, summary = self.driver.run(self._carry(), self.run_keys, self.values, first.chunk_index,
                                         first.vec_step, length)
        agent = jax.device_get(carry.agent)
        sent = self.driver.last_chunk_actions()  # (length, K·num_envs, *action shape)
        elapsed = _time.perf_counter() - start
        E, offset = first.num_envs, 0
        for i, (m, k) in enumerate(zip(self.members, self.sizes)):
            part = slice(offset, offset + k)
            m.host.log_actions(sent[:, offset * E:(offset + k) * E])
            offset += k
            mine = HostCarry(jax.tree.map(lambda x: x[part], agent), carry.obs[part],
                             carry.episode_return[part], carry.episode_length[part])
            try:  # each member is charged its share of the chunk's time (by seeds)
                m.absorb_chunk(mine, jax.tree.map(lambda x: x[part], summary), length, elapsed * k / self.K)
            except QLearnError as e:
                raise QLearnError(f"sweep config {self.describe(i)}: {e}") from None
        return elapsed
