# Adaptation of a frozen base model (docs/adaptation.md): pipelines/adapt.py.
method: controlnet           # controlnet (ours) | omnicontrolnet | finetune (baselines)
control: action              # action (few-shot labels, CFG) | target (canonical pelvis XZ)
base_variant: incontext_15f  # the pretrained base: models/<base_variant>/model.ckpt
base_checkpoint: models/${adapt.base_variant}/model.ckpt
# few-shot labelled data (control=action): <data_root>/<label>/<motion files>; empty: the embedded
# SYNTHETIC clips of jump, kick, punch, run, walk (primal.data.synthetic_actions), written to synthetic_dir
data_root: ""
synthetic_dir: data/raw/actions
synthetic_profile: ${oc.select:adapt.by_profile.${profile_name}.synthetic_profile,cpu}
store_dir: data/prepared_actions   # the labelled clips, read and split (train/, test/)
test_fraction: 0.25
min_frames: 16
on_error: skip               # skip: bad files are reported | raise: stop at the first
gamma: 1.0                   # CFG scale at inference (0: the base model, 1: the adaptor); stored with the adaptor's config
# optimisation (the paper: lr 1e-4; action batch 16 for ~1000 epochs, target batch 256 for ~100 epochs)
lr: ${oc.select:adapt.by_profile.${profile_name}.lr,1.0e-4}
batch_size: ${oc.select:adapt.by_profile.${profile_name}.batch_size.${adapt.control},${adapt.paper_batch.${adapt.control}}}
max_steps: ${oc.select:adapt.by_profile.${profile_name}.max_steps.${adapt.control},${adapt.paper_steps.${adapt.control}}}
paper_batch: {action: 16, target: 256}
paper_steps: {action: 16000, target: 200000}   # ~1000 epochs of ~250 windows / batch 16; ~100 epochs of AMASS (set for your data)
ema_decay: ${oc.select:adapt.by_profile.${profile_name}.ema_decay,0.999}
ema_start_frac: 0.05
ckpt_every: ${oc.select:adapt.by_profile.${profile_name}.ckpt_every,1000}
log_every_n_steps: ${oc.select:adapt.by_profile.${profile_name}.log_every_n_steps,25}
resume: true
by_profile:
  smoke:
    synthetic_profile: smoke
    batch_size: {action: 4, target: 4}
    max_steps: {action: 4, target: 4}
    ckpt_every: 2
    log_every_n_steps: 1
  cpu:
    synthetic_profile: cpu
    lr: 1.0e-3               # as the cpu pretraining: a short run at the paper's 1e-4 barely moves
    ema_decay: 0.99
    batch_size: {action: 16, target: 16}   # target: the paper 256; 64 measured 4x slower per step (docs/adaptation.md)
    max_steps: {action: 300, target: 300}
    ckpt_every: 100
variant: ${adapt.method}_${adapt.control}
ckpt_dir: checkpoints/adapt/${adapt.variant}
out_dir: models/adapt/${adapt.variant}
report_dir: reports/adapt/${adapt.variant}
