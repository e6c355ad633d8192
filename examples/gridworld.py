"""The introduction's GridWorld: Q-learning for 1000 episodes on 16 seeds, checked against the optimum."""

import qlearn as ql
from qlearn.viz.text import render_policy

env = ql.make("gridworld")  # 4x4, start (0,0), goal +1 at (0,3), -1 at (1,1); actions 0 up 1 down 2 left 3 right
run = ql.train(env, algo="q-learning", episodes=1000, seeds=16, alpha=0.1, gamma=0.9, epsilon=0.1)
print(render_policy(env.layout(), run.greedy_policy()[0], title="Learned greedy policy (seed 0):"))
values = run.evaluate(exact=True)  # exact value of each seed's greedy policy
optimum = ql.solve(env, gamma=0.9).value  # value iteration: 0.81
print(f"optimal in {sum(abs(v - optimum) < 1e-6 for v in values)} of 16 seeds (V* = {optimum:.2f})")
