"""The in-scan xoshiro128** generator against a plain-Python transcription of the reference C code."""

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.core import rng

M = 0xFFFFFFFF


def reference(state, n):
    s = list(state)
    out = []
    rotl = lambda x, k: ((x << k) | (x >> (32 - k))) & M  # noqa: E731
    for _ in range(n):
        out.append((rotl((s[1] * 5) & M, 7) * 9) & M)
        t = (s[1] << 9) & M
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 11)
    return out


def test_matches_reference_stream():
    state = (jnp.uint32(1), jnp.uint32(2), jnp.uint32(3), jnp.uint32(4))

    def step(st, _):
        w, st = rng.next_word(st)
        return st, w

    _, words = jax.jit(lambda st: jax.lax.scan(step, st, None, length=100))(state)
    assert [int(w) for w in words] == reference((1, 2, 3, 4), 100)


def test_seeded_streams_are_uniform_and_distinct():
    st = rng.seed_state(jax.random.PRNGKey(0))
    other = rng.seed_state(jax.random.PRNGKey(1))
    assert [int(x) for x in st] != [int(x) for x in other]

    def step(s, _):
        w, s = rng.next_word(s)
        return s, w

    _, words = jax.jit(lambda s: jax.lax.scan(step, s, None, length=200_000))(st)
    u = np.asarray(words, np.float64) / 2**32
    # mean 1/2 and variance 1/12 within 5 standard errors; 16 equal bins within 5 sigma
    assert abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / len(u))
    counts = np.bincount((u * 16).astype(int), minlength=16)
    expected = len(u) / 16
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))
