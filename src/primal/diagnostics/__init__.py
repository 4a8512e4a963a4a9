"""Diagnostics: measured answers to "why does the model do that?" (not the perceptual study of
:mod:`primal.study`). Each runs from one entry point in ``pipelines/`` and writes
``reports/diagnostics/<name>/``; the settings are ``conf/diagnostics/default.yaml``.

- :mod:`~primal.diagnostics.context`: the one context of a run (initial states, betas, metric
  config, pose distance, models, device), made once;
- :mod:`~primal.diagnostics.outputs`: how each publishes (its folder at once, then MLflow);
- :mod:`~primal.diagnostics.measures`: the rollout fidelity measures (speed windows, jitter, turning,
  skating, transitions, restarts, pace) and their thresholds;
- :mod:`~primal.diagnostics.fidelity` (stage ``fidelity``): one cause per row, with
  :mod:`~primal.diagnostics.rows` (the rows), :mod:`~primal.diagnostics.rollouts` (free-running,
  teacher-forced, noise spread), :mod:`~primal.diagnostics.restarts` and
  :mod:`~primal.diagnostics.fidelity_tables`;
- :mod:`~primal.diagnostics.real_seeds` (``pipelines/real_seeds.py``, not a DVC stage: its clips lie
  outside the repository): continuations of real clips;
- :mod:`~primal.diagnostics.corpus_coverage` (``pipelines/corpus_coverage.py``, not a DVC stage either):
  how much of real motion lies inside the training corpus's joint-rotation ranges;
- :mod:`~primal.diagnostics.cbg_weights`, :mod:`~primal.diagnostics.cbg_long` (stages of the same
  names): classifier-based guidance against its weights and K, and over 8 s;
- :mod:`~primal.diagnostics.gamma_sweep` (stage ``gamma_sweep``): the action adaptor against its CFG scale.

Every ``run(cfg, root)`` takes the composed config and the repository root (relative paths of the
config resolve against it).
"""
