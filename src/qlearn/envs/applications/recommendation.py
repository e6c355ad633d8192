"""``recommendation``: choosing slates for a user whose satisfaction follows what they consume —
the long-term-satisfaction model of RecSim (Ie et al. 2019), made finite.

``docs`` candidate documents each have a clickbaitiness c, one of ``levels`` values from kale (0)
to chocolate (1) (document d has level d mod levels). Each step the recommender shows a slate of
``slate`` of them (unordered: C(docs, slate) actions). The user picks one or none by a
conditional logit: document i with probability ∝ exp(``choice_beta``·c_i), nothing with
probability ∝ exp(``choice_beta``·``no_click``) — clickbait attracts. A click moves the user's
net positive exposure as in RecSim, npe' = ``memory``·npe − 2(c − ½) (chocolate lowers it, kale
raises it; RecSim's innovation noise is left out), and pays the engagement
satisfaction(npe') × (c·``choc_mean`` + (1 − c)·``kale_mean``), satisfaction = σ(``sensitivity``·npe)
(RecSim draws a log-normal engagement around this scale; the mean is what is paid here). No
click changes nothing and pays 0. npe lives on ``bins`` points spanning ±1/(1 − memory), and
a new npe between two points goes to each with the probability that keeps its mean (linear
interpolation). The state is (npe point, last document clicked or none), so that a learner sees
what was consumed (SlateQ learns per document); the reward and the next state depend on the
slate only through the document clicked, the assumption under which SlateQ's decomposition
Q(s, A) = Σ_i P(i | s, A)·Q̄(s, i) is exact. γ 0.95; the user starts at npe 0.

Baselines: ``myopic`` (the slate with the highest expected engagement now) and ``random``
(uniform over slates). ``slate_model()`` gives a slate learner (``slateq``) the choice
probabilities and which document each state's last click was.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import check_range


class Recommendation(ApplicationEnv):
    """RecSim's long-term satisfaction, finite (the module docstring has the model)."""

    def __init__(self, docs: int = 6, levels: int = 5, slate: int = 2, bins: int = 11, memory: float = 0.7,
                 sensitivity: float = 1.0, choc_mean: float = 5.0, kale_mean: float = 4.0, choice_beta: float = 2.0,
                 no_click: float = 0.5, gamma: float = 0.95):
        D = int(check_range("docs", docs, 1, 12, integer=True))
        L = int(check_range("levels", levels, 1, 100, integer=True))
        k = int(check_range("slate", slate, 1, D, integer=True))
        B = int(check_range("bins", bins, 2, 201, integer=True))
        mem = float(check_range("memory", memory, 0.0, 1.0, high_open=True))  # at 1 npe grows without bound
        sens = float(check_range("sensitivity", sensitivity, 0.0))
        choc = float(check_range("choc_mean", choc_mean, 0.0, low_open=True))
        kale = float(check_range("kale_mean", kale_mean, 0.0, low_open=True))
        beta, null = float(check_range("choice_beta", choice_beta, 0.0)), float(check_range("no_click", no_click))
        self.clickbait = (np.arange(D) % L) / max(L - 1, 1)
        self.slates = list(combinations(range(D), k))
        A, self.num_docs = len(self.slates), D
        bound = 1.0 / (1.0 - mem)
        self.npe = np.linspace(-bound, bound, B)
        self.memory, self.sensitivity, self.choc_mean, self.kale_mean = mem, sens, choc, kale
        # P(click i | slate) over documents and "none" (index D): it does not depend on the user's state
        choice = np.zeros((A, D + 1))
        for a, s in enumerate(self.slates):
            w = np.exp(beta * self.clickbait[list(s)])
            z = w.sum() + np.exp(beta * null)
            choice[a, list(s)] = w / z
            choice[a, D] = np.exp(beta * null) / z
        self.choice = choice
        S = B * (D + 1)  # (npe point, last click: a document or none)
        P, paid = np.zeros((S, A, S)), np.zeros((S, A, S))  # probabilities, probability × reward
        for b in range(B):
            for last in range(D + 1):
                i = self.index(b, last)
                for a in range(A):
                    for doc in range(D + 1):
                        p = choice[a, doc]
                        if p == 0:
                            continue
                        if doc == D:  # nothing clicked: nothing changes, nothing paid
                            P[i, a, self.index(b, D)] += p
                            continue
                        new = mem * self.npe[b] - 2.0 * (self.clickbait[doc] - 0.5)
                        r = self.engagement(doc, new)
                        for nb, w in self._interpolate(new):
                            j = self.index(nb, doc)
                            P[i, a, j] += p * w
                            paid[i, a, j] += p * w * r
        R = np.divide(paid, P, out=np.zeros_like(P), where=P > 0)
        init = np.zeros(S)
        init[self.index(B // 2 if B % 2 else int(np.argmin(np.abs(self.npe))), D)] = 1.0
        self.state_names = tuple(f"npe {self.npe[b]:+.2f} last {'-' if last == D else last}"
                                 for b in range(B) for last in range(D + 1))
        self.action_names = tuple("+".join(str(d) for d in s) for s in self.slates)
        mdp = TabularMDP(P, R, initial=init, name="recommendation")
        kwargs = dict(docs=D, levels=L, slate=k, bins=B, memory=mem, sensitivity=sens, choc_mean=choc,
                      kale_mean=kale, choice_beta=beta, no_click=null, gamma=float(gamma))
        super().__init__(mdp, "recommendation", kwargs, gamma)

    def index(self, b: int, last: int) -> int:
        return int(b) * (self.num_docs + 1) + int(last)

    def engagement(self, doc: int, npe: float) -> float:
        c = self.clickbait[doc]
        satisfaction = 1.0 / (1.0 + np.exp(-self.sensitivity * npe))
        return float(satisfaction * (c * self.choc_mean + (1.0 - c) * self.kale_mean))

    def _interpolate(self, x: float):
        """The two npe points around ``x`` with the weights that keep its mean."""
        x = float(np.clip(x, self.npe[0], self.npe[-1]))
        hi = int(np.clip(np.searchsorted(self.npe, x), 1, len(self.npe) - 1))
        lo = hi - 1
        w = (x - self.npe[lo]) / (self.npe[hi] - self.npe[lo])
        return [(j, v) for j, v in ((lo, 1.0 - w), (hi, w)) if v > 0]

    def slate_model(self) -> tuple[np.ndarray, np.ndarray]:
        """(choice (slates, docs + 1): P(click i | slate), index docs = none; clicked (S,): the
        document each state's last click was, docs for none) — what SlateQ needs."""
        clicked = np.tile(np.arange(self.num_docs + 1), len(self.npe))
        return self.choice, clicked

    def baselines(self) -> dict[str, np.ndarray]:
        mdp = self.to_mdp()
        immediate = (mdp.transitions * mdp.rewards).sum(-1)  # (S, A) expected engagement now
        return {"myopic": np.argmax(immediate, axis=1).astype(np.int64),
                "random": np.full((self.num_states, self.num_actions), 1.0 / self.num_actions)}
