"""The tabular family's training: one compiled program steps every seed of a finite MDP.

``trainer`` (``TabularTrainer``: budget, chunks, checkpoint and restore), ``engine`` (the
jitted chunk over seeds, shared by sweeps), ``records`` (episode bookkeeping) and ``run``
(``Run``, the finite-MDP run every tabular, option and hierarchy learner returns; the games
family's run extends it)."""
