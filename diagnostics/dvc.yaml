# Diagnostics outside the default `dvc repro` (which reads ./dvc.yaml only), on top of its outputs: the
# fidelity study's other causes (K, spacing, post-processing, seed velocity, teacher forcing) and its
# training-recipe rows (three more pretrainings of the pipeline's InContext), the protocols on each runtime, the CBG weight and long-horizon studies and the
# CFG-scale sweep: about 35 minutes on two cores at the cpu profile, kept out of the default DAG's budget
# (reports/stage_times.md). Run them with
#   dvc repro diagnostics/dvc.yaml
# Stages run from the repository root (wdir: ..) with its params.yaml, like ./dvc.yaml's.
vars:
  - ../params.yaml

stages:
  pretrain:  # the training recipes of the fidelity study: the pipeline's InContext, one recipe change each
    foreach:
      incontext_15f_release: {model: incontext, horizon: 15, extra: train.normalize=false}  # fidelity study: the release's recipe
      incontext_15f_fk_unscaled: {model: incontext, horizon: 15, extra: train.loss.standardised_fk_scale=1.0}  # fidelity study: FK terms at 1
      incontext_15f_cosine: {model: incontext, horizon: 15, extra: train.lr_schedule=cosine}  # fidelity study: lr decayed to 0
    do:
      wdir: ..
      cmd: >-
        python pipelines/pretrain.py profile=${profile} device=${device} model=${item.model}
        data.horizon=${item.horizon} train.variant=${key} train.resume=true ${item.extra}
      params: [profile, device]
      deps:
        - data/prepared
        - pipelines/pretrain.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
        - src/primal/diffusion
        - src/primal/io_utils.py
        - src/primal/models
        - src/primal/motion
        - src/primal/report
        - src/primal/stages/__init__.py
        - src/primal/stages/common.py
        - src/primal/stages/pretraining.py
        - src/primal/stages/sweep_callback.py
        - src/primal/stages/training.py
        - src/primal/tracking.py
        - src/primal/train
        - conf
      outs:
        - models/${key}
      metrics:
        - reports/pretrain/${key}/metrics.json:
            cache: false
      plots:
        - reports/pretrain/${key}/loss.csv:
            cache: false
            x: step
            y: loss
        - reports/pretrain/${key}/validation.csv:
            cache: false
            x: step
            y: val/loss
        - reports/pretrain/${key}/loss.png:
            cache: false

  fidelity_recipes:  # the fidelity study with its training-recipe rows (diagnostics.fidelity.compare_models)
    wdir: ..
    cmd: >-
      python pipelines/fidelity.py profile=${profile} device=${device}
      'diagnostics.fidelity.compare_models=[incontext_15f_release,incontext_15f_fk_unscaled,incontext_15f_cosine]'
      'diagnostics.fidelity.rows=[]' diagnostics.fidelity.out_dir=reports/diagnostics/fidelity_recipes
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/incontext_15f_release
      - models/incontext_15f_fk_unscaled
      - models/incontext_15f_cosine
      - reports/data/data_report.json
      - pipelines/fidelity.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/context.py
      - src/primal/diagnostics/fidelity.py
      - src/primal/diagnostics/fidelity_tables.py
      - src/primal/diagnostics/measures.py
      - src/primal/diagnostics/outputs.py
      - src/primal/diagnostics/paces.py
      - src/primal/diagnostics/restarts.py
      - src/primal/diagnostics/rollouts.py
      - src/primal/diagnostics/rows.py
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/fidelity_recipes/fidelity.md: {cache: false}
      - reports/diagnostics/fidelity_recipes/fidelity.csv: {cache: false}
      - reports/diagnostics/fidelity_recipes/fidelity.tex: {cache: false}
      - reports/diagnostics/fidelity_recipes/skating.md: {cache: false}
      - reports/diagnostics/fidelity_recipes/skating.csv: {cache: false}
      - reports/diagnostics/fidelity_recipes/skating.tex: {cache: false}
      - reports/diagnostics/fidelity_recipes/transitions.md: {cache: false}
      - reports/diagnostics/fidelity_recipes/transitions.csv: {cache: false}
      - reports/diagnostics/fidelity_recipes/transitions.tex: {cache: false}
      - reports/diagnostics/fidelity_recipes/seed_paces.md: {cache: false}
      - reports/diagnostics/fidelity_recipes/seed_paces.csv: {cache: false}
      - reports/diagnostics/fidelity_recipes/seed_paces.tex: {cache: false}
      - reports/diagnostics/fidelity_recipes/paces.md: {cache: false}
      - reports/diagnostics/fidelity_recipes/paces.csv: {cache: false}
      - reports/diagnostics/fidelity_recipes/paces.tex: {cache: false}
      - reports/diagnostics/fidelity_recipes/speed.png: {cache: false}
      - reports/diagnostics/fidelity_recipes/seed_paces.png: {cache: false}
    metrics:
      - reports/diagnostics/fidelity_recipes/fidelity.json: {cache: false}


  fidelity_causes:  # the fidelity study's other causes, beside the pipeline's model: K, spacing, post-processing,
    # seed velocity, teacher forcing (the default DAG's stage fidelity has its training budget and temperatures)
    wdir: ..
    cmd: >-
      python pipelines/fidelity.py profile=${profile} device=${device}
      'diagnostics.fidelity.rows=[sampler_steps,spacing,post_processing,seed_velocity,exposure]'
      diagnostics.fidelity.out_dir=reports/diagnostics/fidelity_causes
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - reports/data/data_report.json
      - pipelines/fidelity.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/context.py
      - src/primal/diagnostics/fidelity.py
      - src/primal/diagnostics/fidelity_tables.py
      - src/primal/diagnostics/measures.py
      - src/primal/diagnostics/outputs.py
      - src/primal/diagnostics/paces.py
      - src/primal/diagnostics/restarts.py
      - src/primal/diagnostics/rollouts.py
      - src/primal/diagnostics/rows.py
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/fidelity_causes/fidelity.md: {cache: false}
      - reports/diagnostics/fidelity_causes/fidelity.csv: {cache: false}
      - reports/diagnostics/fidelity_causes/fidelity.tex: {cache: false}
      - reports/diagnostics/fidelity_causes/skating.md: {cache: false}
      - reports/diagnostics/fidelity_causes/skating.csv: {cache: false}
      - reports/diagnostics/fidelity_causes/skating.tex: {cache: false}
      - reports/diagnostics/fidelity_causes/transitions.md: {cache: false}
      - reports/diagnostics/fidelity_causes/transitions.csv: {cache: false}
      - reports/diagnostics/fidelity_causes/transitions.tex: {cache: false}
      - reports/diagnostics/fidelity_causes/seed_paces.md: {cache: false}
      - reports/diagnostics/fidelity_causes/seed_paces.csv: {cache: false}
      - reports/diagnostics/fidelity_causes/seed_paces.tex: {cache: false}
      - reports/diagnostics/fidelity_causes/paces.md: {cache: false}
      - reports/diagnostics/fidelity_causes/paces.csv: {cache: false}
      - reports/diagnostics/fidelity_causes/paces.tex: {cache: false}
      - reports/diagnostics/fidelity_causes/speed.png: {cache: false}
      - reports/diagnostics/fidelity_causes/seed_paces.png: {cache: false}
    metrics:
      - reports/diagnostics/fidelity_causes/fidelity.json: {cache: false}


  runtimes:  # the realism and impulse protocols on torch and on ONNX Runtime int8, side by side (docs/models.md#runtimes)
    wdir: ..
    cmd: python pipelines/runtimes.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/adaln_15f
      - reports/data/data_report.json
      - pipelines/runtimes.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/context.py
      - src/primal/diagnostics/measures.py
      - src/primal/diagnostics/outputs.py
      - src/primal/diagnostics/runtimes.py
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/evaluation.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/runtimes/runtimes.md: {cache: false}
      - reports/diagnostics/runtimes/runtimes.csv: {cache: false}
      - reports/diagnostics/runtimes/runtimes.tex: {cache: false}
    metrics:
      - reports/diagnostics/runtimes/runtimes.json: {cache: false}

  cbg_weights:  # CBG control errors vs guidance weight and K (same goals and states as evaluate@cbg; primal.diagnostics.cbg_weights)
    wdir: ..
    cmd: python pipelines/cbg_weights.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/adaln_15f
      - reports/data/data_report.json
      - pipelines/cbg_weights.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/cbg_weights.py
      - src/primal/diagnostics/outputs.py
      - src/primal/diagnostics/context.py
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/evaluation.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/cbg_weights/cbg_weights.md: {cache: false}
      - reports/diagnostics/cbg_weights/cbg_weights.csv: {cache: false}
      - reports/diagnostics/cbg_weights/cbg_weights.tex: {cache: false}
    metrics:
      - reports/diagnostics/cbg_weights/cbg_weights.json: {cache: false}

  cbg_long:  # CBG over 8 s with both guidance modes, errors at the end (primal.diagnostics.cbg_long)
    wdir: ..
    cmd: python pipelines/cbg_long.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/adaln_15f
      - reports/data/data_report.json
      - pipelines/cbg_long.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/cbg_long.py
      - src/primal/diagnostics/outputs.py
      - src/primal/diagnostics/context.py
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/evaluation.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/cbg_long/cbg_long.md: {cache: false}
      - reports/diagnostics/cbg_long/cbg_long.csv: {cache: false}
      - reports/diagnostics/cbg_long/cbg_long.tex: {cache: false}
    metrics:
      - reports/diagnostics/cbg_long/cbg_long.json: {cache: false}

  gamma_sweep:  # R-precision and realism vs the CFG scale: a Hydra multirun of pipelines/evaluate_adapt.py under one MLflow parent (primal.diagnostics.gamma_sweep)
    wdir: ..
    cmd: python pipelines/gamma_sweep.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - models/adapt/controlnet_action
      - models/classifier
      - models/incontext_15f
      - data/prepared
      - data/prepared_actions
      - reports/adapt/data/data_report.json
      - pipelines/gamma_sweep.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diagnostics/__init__.py
      - src/primal/diagnostics/gamma_sweep.py
      - src/primal/diagnostics/outputs.py
      - src/primal/io_utils.py
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/sweep_callback.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/diagnostics/gamma_sweep/gamma_sweep.md: {cache: false}
      - reports/diagnostics/gamma_sweep/gamma_sweep.csv: {cache: false}
      - reports/diagnostics/gamma_sweep/gamma_sweep.tex: {cache: false}
      - reports/diagnostics/gamma_sweep/gamma_sweep.png: {cache: false}
    metrics:
      - reports/diagnostics/gamma_sweep/gamma_sweep.json: {cache: false}
