"""xoshiro128** inside the training loop, seeded by ``jax.random``.

jax.random's threefry costs about 30 ns per 32-bit word on a CPU core — more than the whole
tabular update it feeds — and drawing a block per chunk must also write and re-read it. The
engine therefore seeds one xoshiro128** state per seed from ``jax.random.bits(key)``, carries it
in the trainer state and advances it inside the loop (a dozen integer ops per word).
xoshiro128** (Blackman & Vigna, "Scrambled linear pseudorandom number generators", 2018/2021)
passes BigCrush; its period 2^128 − 1 is far beyond any run. Same key ⇒ same stream, so runs are
bit-for-bit reproducible and resumable, whatever the chunk size.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _rotl(x, k: int):
    return (x << k) | (x >> (32 - k))


def seed_state(key) -> tuple:
    """A xoshiro128** state (four uint32 scalars) from a jax.random key (never all zero)."""
    s = jax.random.bits(key, (4,), jnp.uint32)
    return (s[0] | jnp.uint32(1), s[1], s[2], s[3])


def next_word(state):
    """One 32-bit output and the advanced state (a tuple of four uint32 scalars)."""
    s0, s1, s2, s3 = state
    result = _rotl(s1 * jnp.uint32(5), 7) * jnp.uint32(9)
    t = s1 << 9
    s2 = s2 ^ s0
    s3 = s3 ^ s1
    s1 = s1 ^ s2
    s0 = s0 ^ s3
    s2 = s2 ^ t
    s3 = _rotl(s3, 11)
    return result, (s0, s1, s2, s3)
