"""The multi-agent (``marl``) family's training: VDN, QMIX and IDQN learners on cooperative games.

``setup`` (configs, envs, learners), ``step`` (one gradient step), ``episodes`` (the recurrent
agents' whole-episode driver), ``host`` (the loop over a PettingZoo env, whose adapter is
``qlearn.envs.games.pettingzoo``), ``run`` (``MarlRun``) and ``trainer`` (``MarlTrainer``)."""
