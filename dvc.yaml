# The DAG that regenerates every table and figure. Each stage is a thin Hydra entry point in
# pipelines/; the stage passes explicit overrides, so `python pipelines/<stage>.py ...` by hand
# and `dvc repro` run the same thing. Parameters: params.yaml.
vars:
  - params.yaml

stages:
  synthesize:
    cmd: python pipelines/synthesize.py profile=${profile}
    params: [profile]
    deps:
      - pipelines/synthesize.py
      - src/primal/data/synthetic.py
      - src/primal/data/coords.py
      - src/primal/body
      - conf/profile/${profile}.yaml
      - conf/data
    outs:
      - data/raw/synthetic

  prepare:
    cmd: python pipelines/prepare.py profile=${profile} data.amass_root="${amass_root}"
    params: [profile, amass_root]
    deps:
      - data/raw/synthetic
      - pipelines/prepare.py
      - src/primal/data
      - src/primal/body
      - conf/profile/${profile}.yaml
      - conf/data
      - conf/body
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
      incontext_15f_release: {model: incontext, horizon: 15, extra: train.normalize=false}  # fidelity study: the release's recipe
      incontext_15f_fk_unscaled: {model: incontext, horizon: 15, extra: train.loss.standardised_fk_scale=1.0}  # fidelity study: FK terms at 1
      incontext_15f_cosine: {model: incontext, horizon: 15, extra: train.lr_schedule=cosine}  # fidelity study: lr decayed to 0
    do:
      cmd: >-
        python pipelines/pretrain.py profile=${profile} device=${device} model=${item.model}
        data.horizon=${item.horizon} train.variant=${key} train.resume=true ${item.extra}
      params: [profile, device]
      deps:
        - data/prepared
        - pipelines/pretrain.py
        - src/primal/models
        - src/primal/diffusion
        - src/primal/train
        - src/primal/body
        - src/primal/motion
        - src/primal/data
        - src/primal/rollout
        - conf/profile/${profile}.yaml
        - conf/model/${item.model}.yaml
        - conf/train
        - conf/diffusion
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
        - reports/pretrain/${key}/loss.png:
            cache: false

  evaluate:  # one (protocol, model) per stage: changing one model re-runs only its own evaluations
    matrix:
      protocol: [realism, impulses, cbg]
      model: [incontext_15f, adaln_15f, incontext_8f, dip, dart]
    cmd: >-
      python pipelines/evaluate.py profile=${profile} device=${device} eval.protocol=${item.protocol}
      eval.part=${item.model}
    params: [profile, device]
    deps:
      - data/prepared
      - models/${item.model}
      - reports/data/data_report.json
      - pipelines/evaluate.py
      - src/primal/eval
      - src/primal/rollout
      - src/primal/models
      - src/primal/diffusion
      - src/primal/train
      - src/primal/body
      - src/primal/motion
      - src/primal/data/store.py
      - src/primal/data/initial_states.py
      - conf/eval/default.yaml
      - conf/profile/${profile}.yaml
      - conf/control/impulses.yaml
      - conf/sampler
    outs:
      - reports/eval/parts/${item.protocol}/${item.model}: {cache: false}

  gather:  # the parts of one protocol -> its report (pipelines/evaluate.py eval.gather=true)
    foreach: [realism, impulses, cbg]
    do:
      cmd: python pipelines/evaluate.py profile=${profile} eval.protocol=${item} eval.gather=true
      params: [profile]
      deps:
        - reports/eval/parts/${item}
        - pipelines/evaluate.py
        - src/primal/eval/protocols
        - src/primal/report/tables.py
        - conf/eval/default.yaml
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

  cbg_weights:  # CBG control errors vs guidance weight and K (same goals and states as evaluate@cbg)
    cmd: python pipelines/cbg_weights.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/adaln_15f
      - reports/data/data_report.json
      - pipelines/cbg_weights.py
      - pipelines/evaluate.py
      - src/primal/data/initial_states.py
      - src/primal/eval
      - src/primal/rollout
      - src/primal/diffusion
      - src/primal/report/tables.py
      - conf/eval/default.yaml
      - conf/profile/${profile}.yaml
    outs:
      - reports/studies/cbg_weights/cbg_weights.md: {cache: false}
      - reports/studies/cbg_weights/cbg_weights.csv: {cache: false}
      - reports/studies/cbg_weights/cbg_weights.tex: {cache: false}
    metrics:
      - reports/studies/cbg_weights/cbg_weights.json: {cache: false}

  cbg_long:  # CBG over 8 s with both guidance modes, errors at the end (pipelines/cbg_long.py)
    cmd: python pipelines/cbg_long.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/adaln_15f
      - reports/data/data_report.json
      - pipelines/cbg_long.py
      - pipelines/evaluate.py
      - src/primal/data/initial_states.py
      - src/primal/eval
      - src/primal/rollout
      - src/primal/diffusion
      - src/primal/report/tables.py
      - conf/eval/default.yaml
      - conf/profile/${profile}.yaml
    outs:
      - reports/studies/cbg_long/cbg_long.md: {cache: false}
      - reports/studies/cbg_long/cbg_long.csv: {cache: false}
      - reports/studies/cbg_long/cbg_long.tex: {cache: false}
    metrics:
      - reports/studies/cbg_long/cbg_long.json: {cache: false}

  fidelity:  # why rollouts lose speed or jitter: one measured cause per row (pipelines/fidelity.py)
    cmd: python pipelines/fidelity.py profile=${profile} device=${device}
    params: [profile, device]
    deps:
      - data/prepared
      - models/incontext_15f
      - models/incontext_15f_release
      - models/incontext_15f_fk_unscaled
      - models/incontext_15f_cosine
      - reports/data/data_report.json
      - pipelines/fidelity.py
      - src/primal/data/initial_states.py
      - src/primal/eval
      - src/primal/rollout
      - src/primal/models
      - src/primal/diffusion
      - src/primal/report/tables.py
      - conf/eval/default.yaml
      - conf/profile/${profile}.yaml
    outs:
      - reports/studies/fidelity/fidelity.md: {cache: false}
      - reports/studies/fidelity/fidelity.csv: {cache: false}
      - reports/studies/fidelity/fidelity.tex: {cache: false}
      - reports/studies/fidelity/real_seeds.md: {cache: false}
      - reports/studies/fidelity/real_seeds.csv: {cache: false}
      - reports/studies/fidelity/real_seeds.tex: {cache: false}
      - reports/studies/fidelity/skating.md: {cache: false}
      - reports/studies/fidelity/skating.csv: {cache: false}
      - reports/studies/fidelity/skating.tex: {cache: false}
      - reports/studies/fidelity/transitions.md: {cache: false}
      - reports/studies/fidelity/transitions.csv: {cache: false}
      - reports/studies/fidelity/transitions.tex: {cache: false}
      - reports/studies/fidelity/speed.png: {cache: false}
    metrics:
      - reports/studies/fidelity/fidelity.json: {cache: false}

  generate:  # the README's demo: 8 s from a test-split initial state with an impulse / a goal
    foreach:
      impulse: impulse=left_kick
      goal: goal.speed=1.0 goal.direction=90
    do:
      cmd: >-
        primal generate ${item} checkpoint=models/incontext_15f/model.ckpt init.split=data/prepared/test
        num_frames=240 num_steps=${demo.num_steps} goal.mode=${demo.mode} goal.w_move=${demo.w_move}
        goal.w_facing=${demo.w_facing}
        device=${device}
        progress=false print_segments=false tracking.enabled=true out=reports/generate/${key}.npz
      params: [device, demo]
      deps:
        - models/incontext_15f
        - data/prepared
        - src/primal/cli.py
        - src/primal/rollout
        - src/primal/io
        - src/primal/eval
        - src/primal/data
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
        - pipelines/evaluate.py
        - src/primal/study
        - src/primal/render
        - src/primal/eval/protocols
        - src/primal/data/initial_states.py
        - src/primal/rollout
        - conf/study
        - conf/eval/default.yaml
        - conf/profile/${profile}.yaml
        - conf/control/impulses.yaml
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
      - src/primal/study
    metrics:
      - reports/study/bpr.json: {cache: false}

  prepare_actions:  # the few-shot labelled clips (embedded SYNTHETIC ones unless actions_root) -> split store
    cmd: python pipelines/prepare_actions.py profile=${profile} adapt.data_root="${actions_root}"
    params: [profile, actions_root]
    deps:
      - pipelines/prepare_actions.py
      - src/primal/data
      - src/primal/body
      - conf/adapt
      - conf/data
      - conf/body
      - conf/profile/${profile}.yaml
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
      - src/primal/eval/action_classifier.py
      - conf/classifier
      - conf/profile/${profile}.yaml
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
        - pipelines/prepare_actions.py
        - src/primal/models
        - src/primal/diffusion
        - src/primal/train
        - src/primal/body
        - src/primal/motion
        - src/primal/data
        - conf/adapt
        - conf/adaptation.yaml
        - conf/train
        - conf/profile/${profile}.yaml
      outs:
        - models/adapt/${key}
      metrics:
        - reports/adapt/${key}/metrics.json: {cache: false}
      plots:
        - reports/adapt/${key}/loss.csv: {cache: false, x: step, y: loss}
        - reports/adapt/${key}/loss.png: {cache: false}

  evaluate_adapt:  # Tab. 3 (action) and target reaching: every adaptor and the base (pipelines/evaluate_adapt.py)
    foreach:
      action: {extra: data/prepared_actions, extra2: models/classifier, report: reports/adapt/data/data_report.json}
      target: {extra: src/primal/eval/protocols/adaptation.py, extra2: src/primal/data/initial_states.py,
               report: reports/data/data_report.json}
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
        - pipelines/evaluate.py
        - src/primal/eval
        - src/primal/rollout
        - src/primal/models
        - src/primal/diffusion
        - src/primal/motion
        - src/primal/body
        - conf/eval/default.yaml
        - conf/profile/${profile}.yaml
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

  gamma_sweep:  # R-precision and realism vs the CFG scale: a Hydra multirun under one MLflow parent (pipelines/gamma_sweep.py)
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
      - pipelines/evaluate_adapt.py
      - pipelines/evaluate.py
      - src/primal/eval
      - src/primal/rollout
      - src/primal/models
      - src/primal/diffusion
      - src/primal/report/tables.py
      - conf/eval/default.yaml
      - conf/profile/${profile}.yaml
    outs:
      - reports/studies/gamma_sweep/gamma_sweep.md: {cache: false}
      - reports/studies/gamma_sweep/gamma_sweep.csv: {cache: false}
      - reports/studies/gamma_sweep/gamma_sweep.tex: {cache: false}
      - reports/studies/gamma_sweep/gamma_sweep.png: {cache: false}
    metrics:
      - reports/studies/gamma_sweep/gamma_sweep.json: {cache: false}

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
      - src/primal/report/tables.py
      - src/primal/report/adapt_tables.py
      - conf/eval/default.yaml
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
