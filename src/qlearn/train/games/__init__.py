"""The games family's training: two-agent learners on a Markov game lowered to its joint-action
MDP and run by the tabular engine. ``trainer`` holds ``GameTrainer`` and ``GameRun``."""
