"""Named mutants of the tabular learning rules: does the fast suite notice each one?

    python benchmarks/named_mutants_tabular.py [NAME-FRAGMENT ...]
    # writes benchmarks/results/named_mutants_tabular.json (_subset.json when NAME-FRAGMENTs are given)

Each mutant is one source edit that breaks a learning rule (ε and 1−ε swapped, γ ignored,
Double Q evaluating with its selector, ...). The script copies HEAD into a scratch directory
(``git archive``), applies one mutant at a time there, runs the fast tabular tests against that copy
and records whether some test failed (killed) or all passed (survived). The checkout in use is
never touched. docs/mutation.md has the results, the deep mutants and mutmut's score.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TESTS = ["tests/agents", "tests/train", "tests/core", "tests/reproductions", "tests/planning", "tests/options",
         "tests/envs/test_discrete_rewards.py", "tests/envs/test_van_hasselt_envs.py"]
MUTANTS = [  # (name, file, original text, mutated text)
    ("epsilon and 1-epsilon swapped", "src/qlearn/core/exploration.py",
     "return eps * uniform_over(mask) + (1.0 - eps) * uniform_over(greedy_ties(q, mask))",
     "return (1.0 - eps) * uniform_over(mask) + eps * uniform_over(greedy_ties(q, mask))"),
    ("gamma ignored", "src/qlearn/train/tabular/engine.py",
     'discount = hyper["gamma"] * (1.0 - term.astype(jnp.float32))',
     'discount = 1.0 * (1.0 - term.astype(jnp.float32))'),
    ("terminal transitions bootstrap", "src/qlearn/train/tabular/engine.py",
     'discount = hyper["gamma"] * (1.0 - term.astype(jnp.float32))',
     'discount = hyper["gamma"] * (1.0 - 0.0 * term.astype(jnp.float32))'),
    ("truncation stops bootstrapping", "src/qlearn/train/tabular/engine.py",
     'discount = hyper["gamma"] * (1.0 - term.astype(jnp.float32))',
     'discount = hyper["gamma"] * (1.0 - done.astype(jnp.float32))'),
    ("Double Q evaluates with its selector", "src/qlearn/agents/tabular/double_q.py",
     "evaluate = jnp.where(first, n2, n1)", "evaluate = select"),
    ("Double Q updates both tables", "src/qlearn/agents/tabular/double_q.py",
     "w2 = jnp.where(first, 0.0, alpha_2)", "w2 = alpha_2"),
    ("Sarsa bootstraps on the max (Q-learning)", "src/qlearn/agents/tabular/sarsa.py",
     "target = sarsa_target(step.reward, step.discount, q[step.next_row], next_action)",
     "target = step.reward + step.discount * q[step.next_row].max()"),
    ("Expected Sarsa on the greedy action", "src/qlearn/core/td.py",
     "v = jnp.sum(jnp.where(probs_t > 0, probs_t * q_t, 0.0), axis=-1)",
     "v = jnp.max(q_t, axis=-1)"),
    ("step size ignored (alpha = 1)", "src/qlearn/agents/tabular/base.py",
     "return table.at[step.row, step.action].add(alpha * td_error)",
     "return table.at[step.row, step.action].add(td_error)"),
    ("per-visit alpha off by one visit", "src/qlearn/core/schedules.py",
     "return jnp.power(jnp.maximum(jnp.asarray(n, jnp.float32), 1.0), p[0])",
     "return jnp.power(jnp.asarray(n, jnp.float32) + 1.0, p[0])"),
    ("UCB-Q bonus dropped", "src/qlearn/agents/tabular/ucb_q.py",
     'target = step.reward + hyper["gamma"] * v_next + bonus',
     'target = step.reward + hyper["gamma"] * v_next'),
    ("UCB exploration bonus sign flipped", "src/qlearn/core/exploration.py",
     "score = jnp.where(n > 0, q + bonus, jnp.inf)", "score = jnp.where(n > 0, q - bonus, jnp.inf)"),
    ("softmax temperature inverted", "src/qlearn/core/exploration.py",
     "z = (qm - jnp.max(qm, axis=-1, keepdims=True)) / tau", "z = (qm - jnp.max(qm, axis=-1, keepdims=True)) * tau"),
    ("greedy ties to the lowest index", "src/qlearn/core/exploration.py",
     "return eps * uniform_over(mask) + (1.0 - eps) * uniform_over(greedy_ties(q, mask))",
     "return eps * uniform_over(mask) + (1.0 - eps) * (jnp.arange(q.shape[-1]) == "
     "jnp.argmax(jnp.where(mask, q, NEG_INF), -1)[..., None])"),
    # options (issue 11)
    ("SMDP-Q bootstraps with gamma, not gamma^k", "src/qlearn/agents/tabular/smdp_q.py",
     'discount = carry["discount"] * step.discount', "discount = step.discount"),
    ("intra-option updates every option (no consistency check)", "src/qlearn/agents/tabular/intra_option_q.py",
     'consistent = hyper["policy"][step.row][:, step.action] > 0', "consistent = jnp.ones(self.O, bool)"),
    ("intra-option U ignores beta (always the max)", "src/qlearn/agents/tabular/intra_option_q.py",
     "u_next = (1.0 - beta_next) * q_next + beta_next * self.next_value(q, step, hyper)",
     "u_next = self.next_value(q, step, hyper) + 0.0 * q_next * beta_next"),
    ("options never terminate by beta (only at the episode's end)", "src/qlearn/agents/tabular/option_learner.py",
     "return step.done | (draws.uniforms[0] < beta)", "return step.done | (beta > 2.0)"),
    ("option model without (1 - beta): the option runs on past termination", "src/qlearn/planning/options.py",
     "lhs = eye - gamma * M * (1.0 - beta)[None, :]", "lhs = eye - gamma * M"),
    ("options learners bootstrap on options that cannot start in s'", "src/qlearn/agents/tabular/option_learner.py",
     "return jnp.where(avail.any(), max_value(q[step.next_row], avail), 0.0)",
     "return jnp.where(avail.any(), jnp.max(q[step.next_row]), 0.0)"),
    # van Hasselt's problems, Maxmin and Weighted Q (issue 14)
    ("Maxmin bootstraps on the updated table, not the minimum", "src/qlearn/agents/tabular/maxmin_q.py",
     "target = q_learning_target(step.reward, step.discount, jnp.min(q[:, step.next_row], axis=0), step.next_mask)",
     "target = q_learning_target(step.reward, step.discount, q[i, step.next_row], step.next_mask)"),
    ("Maxmin acts on its first table", "src/qlearn/agents/tabular/maxmin_q.py",
     'return jnp.min(tables["q"][:, row], axis=0)', 'return tables["q"][0, row]'),
    ("Weighted Q bootstraps on the max", "src/qlearn/core/td.py",
     "v = jnp.sum(jnp.where(mask_t, w * q_t, 0.0), axis=-1)", "v = max_value(q_t, mask_t) + 0.0 * jnp.sum(w)"),
    ("Weighted Q variance of the targets, not of the estimate (no omega)", "src/qlearn/agents/tabular/weighted_q.py",
     'var = jnp.maximum(tables["q2"][row] - tables["q"][row] ** 2, 0.0) * tables["omega"][row]',
     'var = jnp.maximum(tables["q2"][row] - tables["q"][row] ** 2, 0.0)'),
    ("Weighted Q sample weights not squared", "src/qlearn/agents/tabular/weighted_q.py",
     "set((1.0 - alpha) ** 2 * w_sa + alpha ** 2)", "set((1.0 - alpha) * w_sa + alpha)"),
    ("per-state epsilon off by one visit", "src/qlearn/agents/tabular/base.py",
     'return sched.at(hyper[name], state.tables["ns"][row] + 1)', 'return sched.at(hyper[name], state.tables["ns"][row])'),
    ("discrete rewards: the engine pays the mean", "src/qlearn/train/tabular/engine.py",
     'r = env["rval"][sa, j, jnp.minimum(m, st.reward_atoms - 1)]',
     'r = r + 0.0 * env["rval"][sa, j, jnp.minimum(m, st.reward_atoms - 1)]'),
]


def run_mutants(mutants: list, tests: list[str], name: str, only: list[str]) -> int:
    """Apply each mutant alone to a copy of HEAD (``git archive``, so no git state changes), run
    ``tests`` there with ``-x`` and write ``benchmarks/results/<name>.json``."""
    root = tempfile.mkdtemp(prefix="qlearn-mutants-")
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "HEAD"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", root], input=archive, check=True)
    results = []
    try:
        for mutant, path, old, new in mutants:
            if only and not any(o in mutant for o in only):
                continue
            f = Path(root) / path
            src = f.read_text()
            if src.count(old) != 1:
                raise SystemExit(f"mutant {mutant!r}: its original text is not in {path} exactly once")
            f.write_text(src.replace(old, new))
            t = time.time()
            try:
                r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
                                   cwd=root, env={**os.environ, "PYTHONPATH": f"{root}/src"},
                                   capture_output=True, text=True, timeout=900)
            finally:
                f.write_text(src)
            failed = [line for line in r.stdout.splitlines() if line.startswith("FAILED")]
            results.append({"mutant": mutant, "file": path, "killed": r.returncode != 0, "by": failed[:1],
                            "seconds": round(time.time() - t)})
            print(json.dumps(results[-1]), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    killed = sum(r["killed"] for r in results)
    # a run of some mutants only does not overwrite the record of all of them
    out = REPO / "benchmarks" / "results" / (f"{name}_subset.json" if only else f"{name}.json")
    out.write_text(json.dumps({"command": f"python benchmarks/{name}.py " + " ".join(only),
                               "date": time.strftime("%Y-%m-%d"), "killed": killed, "of": len(results),
                               "mutants": results}, indent=1))
    print(f"{killed} of {len(results)} killed; wrote {out}")
    return 0 if killed == len(results) else 1


def main(only: list[str]) -> int:
    return run_mutants(MUTANTS, TESTS, "named_mutants_tabular", only)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
