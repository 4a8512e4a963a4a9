# The DAG that regenerates every table and figure. Each stage is a thin Hydra entry point in
# pipelines/; the stage passes explicit overrides, so `python pipelines/<stage>.py ...` by hand
# and `dvc repro` run the same thing. Parameters: params.yaml. Each stage depends on the code its
# entry point imports (the library's subpackages as folders; tests/test_dvc_deps.py computes the
# import closure and fails on a file left out) and on `conf` whole, since it records the resolved config.
vars:
  - params.yaml

stages:
  synthesize:
    cmd: python pipelines/synthesize.py profile=${profile}
    params: [profile]
    deps:
      - pipelines/synthesize.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/io_utils.py
      - src/primal/motion
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/data.py
      - src/primal/stages/sweep_callback.py
      - src/primal/tracking.py
      - conf
    outs:
      - data/raw/synthetic

  prepare:
    cmd: python pipelines/prepare.py profile=${profile} data.amass_root="${amass_root}" bvh.joint_map="${bvh_joint_map}"
    params: [profile, amass_root, bvh_joint_map]
    deps:
      - data/raw/synthetic
      - pipelines/prepare.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/io_utils.py
      - src/primal/motion
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/data.py
      - src/primal/stages/sweep_callback.py
      - src/primal/tracking.py
      - conf
    outs:
      - data/prepared
      - reports/data/data_report.md:
          cache: false
    metrics:
      - reports/data/data_report.json:
          cache: false

  pretrain:
    foreach:
      incontext_15f: {model: incontext, horizon: 15, extra: train.keep_steps=true}  # steps/: the fidelity study's budget rows
      adaln_15f: {model: adaln, horizon: 15, extra: ""}
      incontext_8f: {model: incontext, horizon: 8, extra: ""}
      dip: {model: dip, horizon: 15, extra: ""}      # baselines: window sizes come from conf/model/<model>.yaml
      dart: {model: dart, horizon: 15, extra: ""}
    do:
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

  pretrain_long:  # the cpu profile's motor model, trained once, long, and committed (README, "The frozen motor model"):
    frozen: true    # `dvc repro` restores it from git and never retrains it; to retrain: set `frozen: false` here
                    # (`dvc unfreeze` cannot write a parametrised stage), `dvc repro pretrain_long`, set it back,
                    # commit models/incontext_15f_long and reports/pretrain/incontext_15f_long
    cmd: >-
      python pipelines/pretrain.py profile=${profile} device=${device} model=incontext data.horizon=15
      train.variant=incontext_15f_long train.resume=true train.max_steps=9000 train.ckpt_every=1500
      train.validation.every=500 train.start_windows=6 train.slow_walk_windows=4 train.loss.foot_contact=2
      train.seed_noise=0.1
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
    outs:              # in git (cache: false): a fresh clone has the model without training
      - models/incontext_15f_long/model.ckpt:
          cache: false
      - models/incontext_15f_long/config.yaml:
          cache: false
    metrics:
      - reports/pretrain/incontext_15f_long/metrics.json:
          cache: false
    plots:
      - reports/pretrain/incontext_15f_long/loss.csv:
          cache: false
          x: step
          y: loss
      - reports/pretrain/incontext_15f_long/validation.csv:
          cache: false
          x: step
          y: val/loss
      - reports/pretrain/incontext_15f_long/loss.png:
          cache: false

  evaluate:  # one model per stage, its three protocols (parts): changing one model re-runs only its own
    foreach: [incontext_15f, adaln_15f, incontext_8f, dip, dart]   # evaluations; one stage, not three, per model
    do:                                                            # saves two start-ups each (reports/stage_times.md)
      cmd: >-
        python pipelines/evaluate.py profile=${profile} device=${device} 'eval.protocol=[realism,impulses,cbg]'
        eval.part=${item}
      params: [profile, device]
      deps:
        - data/prepared
        - models/${item}
        - reports/data/data_report.json
        - pipelines/evaluate.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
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
        - reports/eval/parts/realism/${item}: {cache: false}
        - reports/eval/parts/impulses/${item}: {cache: false}
        - reports/eval/parts/cbg/${item}: {cache: false}

  gather:  # the parts of one protocol -> its report (pipelines/evaluate.py eval.gather=true)
    foreach: [realism, impulses, cbg]
    do:
      cmd: python pipelines/evaluate.py profile=${profile} eval.protocol=${item} eval.gather=true
      params: [profile]
      deps:
        - reports/eval/parts/${item}
        - pipelines/evaluate.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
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
        - reports/eval/${item}/per_sequence.csv: {cache: false}
        - reports/eval/${item}/config.yaml: {cache: false}
      metrics:
        - reports/eval/${item}/metrics.json: {cache: false}
      plots:
        - reports/eval/${item}/traces.csv: {cache: false, x: frame}
        - reports/eval/${item}/foot_height.png: {cache: false}
        - reports/eval/${item}/speed.png: {cache: false}
        - reports/eval/${item}/metrics.png: {cache: false}

  fidelity:  # why rollouts lose speed or jitter: one measured cause per row (primal.diagnostics.fidelity).
    # Here the pipeline's model, its training budget and the sampler temperatures; the other causes (K, spacing,
    # post-processing, seed velocity, exposure) and the training-recipe rows (three more pretrainings) are
    # diagnostics/dvc.yaml's, outside the default repro (its time budget, reports/stage_times.md).
    # The real-clip continuations read clips outside the repository: pipelines/real_seeds.py, not a stage.
    cmd: >-
      python pipelines/fidelity.py profile=${profile} device=${device} diagnostics.fidelity.model=${motor_model}
      'diagnostics.fidelity.rows=[training_budget,temperature]'
      'diagnostics.fidelity.temperatures=[{temperature:1.0,temperature_from_t:0},{temperature:1.5,temperature_from_t:40}]'
    params: [profile, device, motor_model]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/${motor_model}/model.ckpt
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
      - reports/diagnostics/fidelity/fidelity.md: {cache: false}
      - reports/diagnostics/fidelity/fidelity.csv: {cache: false}
      - reports/diagnostics/fidelity/fidelity.tex: {cache: false}
      - reports/diagnostics/fidelity/skating.md: {cache: false}
      - reports/diagnostics/fidelity/skating.csv: {cache: false}
      - reports/diagnostics/fidelity/skating.tex: {cache: false}
      - reports/diagnostics/fidelity/transitions.md: {cache: false}
      - reports/diagnostics/fidelity/transitions.csv: {cache: false}
      - reports/diagnostics/fidelity/transitions.tex: {cache: false}
      - reports/diagnostics/fidelity/seed_paces.md: {cache: false}
      - reports/diagnostics/fidelity/seed_paces.csv: {cache: false}
      - reports/diagnostics/fidelity/seed_paces.tex: {cache: false}
      - reports/diagnostics/fidelity/paces.md: {cache: false}
      - reports/diagnostics/fidelity/paces.csv: {cache: false}
      - reports/diagnostics/fidelity/paces.tex: {cache: false}
      - reports/diagnostics/fidelity/speed.png: {cache: false}
      - reports/diagnostics/fidelity/seed_paces.png: {cache: false}
    metrics:
      - reports/diagnostics/fidelity/fidelity.json: {cache: false}

  generate:  # the README's demo: 8 s from a test-split initial state with an impulse / a goal
    foreach:
      impulse: impulse=left_kick
      goal: goal.speed=1.0 goal.direction=90
    do:
      cmd: >-
        primal generate ${item} checkpoint=models/${motor_model}/model.ckpt init.split=data/prepared/test
        num_frames=240 num_steps=${demo.num_steps} goal.mode=${demo.mode} goal.w_move=${demo.w_move}
        goal.w_facing=${demo.w_facing}
        device=${device}
        progress=false print_segments=false tracking.enabled=true out=reports/generate/${key}.npz
      params: [device, demo, motor_model]
      deps:
        - models/${motor_model}/model.ckpt
        - data/prepared
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/cli.py
        - src/primal/data
        - src/primal/diffusion
        - src/primal/eval
        - src/primal/io
        - src/primal/io_utils.py
        - src/primal/models
        - src/primal/motion
        - src/primal/rollout
        - src/primal/stages/__init__.py
        - src/primal/stages/sweep_callback.py
        - src/primal/tracking.py
        - conf/generate.yaml
        - conf/control/impulses.yaml
      outs:
        - reports/generate/${key}.npz
      metrics:
        - reports/generate/${key}.json: {cache: false}

  videos:  # perceptual-study sets: InContext vs each baseline, side by side, blind (pipelines/videos.py, docs/study.md)
    foreach: [realism, impulses]
    do:
      cmd: python pipelines/videos.py profile=${profile} device=${device} study.protocol=${item}
      params: [profile, device]
      deps:
        - data/prepared
        - models/incontext_15f
        - models/dip
        - models/dart
        - reports/data/data_report.json
        - pipelines/videos.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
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
        - src/primal/stages/study_sets.py
        - src/primal/stages/sweep_callback.py
        - src/primal/study
        - src/primal/tracking.py
        - conf
      outs:
        - reports/study/${item}
        - reports/study/keys/${item}.json

  study_score:  # the answers in ${study_answers} (none: "no answers") -> BPR per baseline (docs/study.md)
    cmd: >-
      primal study score ${study_answers} --set reports/study/realism --set reports/study/impulses
      --out reports/study/bpr.json
    params: [study_answers]
    deps:
      - ${study_answers}
      - reports/study/realism
      - reports/study/impulses
      - reports/study/keys/realism.json
      - reports/study/keys/impulses.json
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/cli.py
      - src/primal/data
      - src/primal/diffusion
      - src/primal/eval
      - src/primal/io
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/sweep_callback.py
      - src/primal/tracking.py
    metrics:
      - reports/study/bpr.json: {cache: false}

  prepare_actions:  # the few-shot labelled clips (embedded SYNTHETIC ones unless actions_root) -> split store
    cmd: python pipelines/prepare_actions.py profile=${profile} adapt.data_root="${actions_root}" bvh.joint_map="${bvh_joint_map}"
    params: [profile, actions_root, bvh_joint_map]
    deps:
      - pipelines/prepare_actions.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/io_utils.py
      - src/primal/motion
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/data.py
      - src/primal/stages/sweep_callback.py
      - src/primal/tracking.py
      - conf
    outs:
      - data/raw/actions
      - data/prepared_actions
      - reports/adapt/data/data_report.md: {cache: false}
    metrics:
      - reports/adapt/data/data_report.json: {cache: false}

  classifier:  # the R-precision action classifier over the labelled train clips (pipelines/classifier.py)
    cmd: python pipelines/classifier.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared_actions
      - pipelines/classifier.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/eval
      - src/primal/io_utils.py
      - src/primal/motion
      - src/primal/stages/__init__.py
      - src/primal/stages/classifier.py
      - src/primal/stages/common.py
      - src/primal/stages/sweep_callback.py
      - src/primal/stages/training.py
      - src/primal/tracking.py
      - src/primal/train
      - conf
    outs:
      - models/classifier
    metrics:
      - reports/adapt/classifier/metrics.json: {cache: false}
    plots:
      - reports/adapt/classifier/confusion.png: {cache: false}

  adapt:  # adaptors of the frozen incontext_15f: methods x controls (pipelines/adapt.py, docs/adaptation.md)
    foreach:
      controlnet_action: {method: controlnet, control: action, data: data/prepared_actions, extra: ""}
      omnicontrolnet_action: {method: omnicontrolnet, control: action, data: data/prepared_actions, extra: ""}
      finetune_action: {method: finetune, control: action, data: data/prepared_actions, extra: ""}
      controlnet_target: {method: controlnet, control: target, data: data/prepared, extra: ""}
      omnicontrolnet_target: {method: omnicontrolnet, control: target, data: data/prepared, extra: ""}
      finetune_target: {method: finetune, control: target, data: data/prepared, extra: ""}
    do:
      cmd: >-
        python pipelines/adapt.py profile=${profile} device=${device} adapt.method=${item.method}
        adapt.control=${item.control} adapt.prepare_data=false ${item.extra}
      params: [profile, device]
      deps:
        - ${item.data}
        - models/incontext_15f
        - pipelines/adapt.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
        - src/primal/diffusion
        - src/primal/io_utils.py
        - src/primal/models
        - src/primal/motion
        - src/primal/report
        - src/primal/rollout
        - src/primal/stages/__init__.py
        - src/primal/stages/adaptation.py
        - src/primal/stages/common.py
        - src/primal/stages/data.py
        - src/primal/stages/sweep_callback.py
        - src/primal/stages/training.py
        - src/primal/tracking.py
        - src/primal/train
        - conf
      outs:
        - models/adapt/${key}
      metrics:
        - reports/adapt/${key}/metrics.json: {cache: false}
      plots:
        - reports/adapt/${key}/loss.csv: {cache: false, x: step, y: loss}
        - reports/adapt/${key}/loss.png: {cache: false}

  evaluate_adapt:  # Tab. 3 (action) and target reaching: every adaptor and the base (pipelines/evaluate_adapt.py)
    foreach:  # an item cannot carry a list: target, with no inputs of its own, repeats two common ones
      action: {extra: data/prepared_actions, extra2: models/classifier, report: reports/adapt/data/data_report.json}
      target: {extra: data/prepared, extra2: reports/data/data_report.json, report: reports/data/data_report.json}
    do:
      cmd: python pipelines/evaluate_adapt.py profile=${profile} device=${device} eval.protocol=${key}
      params: [profile, device]
      deps:
        - models/adapt/controlnet_${key}
        - models/adapt/omnicontrolnet_${key}
        - models/adapt/finetune_${key}
        - models/incontext_15f
        - data/prepared
        - ${item.extra}
        - ${item.extra2}
        - ${item.report}
        - pipelines/evaluate_adapt.py
        - src/primal/__init__.py
        - src/primal/body
        - src/primal/data
        - src/primal/diffusion
        - src/primal/eval
        - src/primal/io_utils.py
        - src/primal/models
        - src/primal/motion
        - src/primal/render
        - src/primal/report
        - src/primal/rollout
        - src/primal/stages/__init__.py
        - src/primal/stages/adapt_evaluation.py
        - src/primal/stages/common.py
        - src/primal/stages/evaluation.py
        - src/primal/stages/sweep_callback.py
        - src/primal/study
        - src/primal/tracking.py
        - conf
      outs:
        - reports/eval/${key}/per_sequence.csv: {cache: false}
        - reports/eval/${key}/config.yaml: {cache: false}
      metrics:
        - reports/eval/${key}/metrics.json: {cache: false}
      plots:
        - reports/eval/${key}/traces.csv: {cache: false, x: frame}
        - reports/eval/${key}/foot_height.png: {cache: false}
        - reports/eval/${key}/speed.png: {cache: false}
        - reports/eval/${key}/metrics.png: {cache: false}

  tables:
    cmd: python pipelines/tables.py profile=${profile}
    params: [profile]
    deps:
      - reports/eval/realism/metrics.json
      - reports/eval/impulses/metrics.json
      - reports/eval/cbg/metrics.json
      - reports/eval/action/metrics.json
      - reports/eval/target/metrics.json
      - reports/data/data_report.json
      - reports/adapt/data/data_report.json
      - reports/study/bpr.json
      - models/incontext_15f/config.yaml
      - models/adaln_15f/config.yaml
      - models/incontext_8f/config.yaml
      - models/dip/config.yaml
      - models/dart/config.yaml
      - models/adapt/controlnet_action/config.yaml
      - models/adapt/omnicontrolnet_action/config.yaml
      - models/adapt/finetune_action/config.yaml
      - models/adapt/controlnet_target/config.yaml
      - models/adapt/omnicontrolnet_target/config.yaml
      - models/adapt/finetune_target/config.yaml
      - pipelines/tables.py
      - src/primal/__init__.py
      - src/primal/body
      - src/primal/data
      - src/primal/diffusion
      - src/primal/io_utils.py
      - src/primal/models
      - src/primal/motion
      - src/primal/render
      - src/primal/report
      - src/primal/rollout
      - src/primal/stages/__init__.py
      - src/primal/stages/common.py
      - src/primal/stages/sweep_callback.py
      - src/primal/stages/tables.py
      - src/primal/study
      - src/primal/tracking.py
      - conf
    outs:
      - reports/tables/table1_realism.md: {cache: false}
      - reports/tables/table1_realism.csv: {cache: false}
      - reports/tables/table1_realism.tex: {cache: false}
      - reports/tables/table2_impulses.md: {cache: false}
      - reports/tables/table2_impulses.csv: {cache: false}
      - reports/tables/table2_impulses.tex: {cache: false}
      - reports/tables/cbg_control.md: {cache: false}
      - reports/tables/cbg_control.csv: {cache: false}
      - reports/tables/cbg_control.tex: {cache: false}
      - reports/tables/table3_action.md: {cache: false}
      - reports/tables/table3_action.csv: {cache: false}
      - reports/tables/table3_action.tex: {cache: false}
      - reports/tables/target_reaching.md: {cache: false}
      - reports/tables/target_reaching.csv: {cache: false}
      - reports/tables/target_reaching.tex: {cache: false}
    plots:
      - reports/tables/figures: {cache: false}

  stage_times:  # the DAG's last: each stage's wall time from its MLflow run (primal.stages.stage_times); differs run to run
    cmd: python pipelines/stage_times.py profile=${profile}
    params: [profile]
    deps:
      - reports/tables/table1_realism.md
      - reports/tables/table3_action.md
      - reports/diagnostics/fidelity/fidelity.json
      - reports/generate/impulse.json
      - reports/generate/goal.json
      - reports/study/bpr.json
      - pipelines/stage_times.py
      - src/primal/__init__.py
      - src/primal/io_utils.py
      - src/primal/stages/__init__.py
      - src/primal/stages/stage_times.py
      - src/primal/stages/sweep_callback.py
      - src/primal/tracking.py
      - conf
    outs:
      - reports/stage_times.md: {cache: false}
    metrics:
      - reports/stage_times.json: {cache: false}
