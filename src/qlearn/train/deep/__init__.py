"""The deep family's training.

``setup`` (configs, env handles, agents), ``step`` (one env step to a transition for every
driver), ``driver`` (the jitted loop over a JAX env, many seeds in one program), ``host`` (the
loop over a Gymnasium env), ``evaluation`` (greedy episodes), ``run`` (``DeepRun``) and
``trainer`` (``DeepTrainer``: budget, chunks, checkpoint and restore)."""
