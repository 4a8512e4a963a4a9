# Adaptation of a frozen base model (docs/adaptation.md): pipelines/prepare_actions.py, pipelines/adapt.py.
# The values here are the paper's; conf/profile/{smoke,cpu}.yaml shrink them under `adapt:`.
# Each key is a field of primal.stages.adaptation.AdaptSettings (a new key needs its field there).
method: controlnet           # controlnet (ours) | omnicontrolnet | finetune (baselines)
control: action              # action (few-shot labels, CFG) | target (canonical pelvis XZ)
base_variant: incontext_15f  # the pretrained base: models/<base_variant>/model.ckpt
base_checkpoint: models/${adapt.base_variant}/model.ckpt
# few-shot labelled data (control=action): <data_root>/<label>/<motion files>; empty: the embedded
# SYNTHETIC clips of jump, kick, punch, run, walk (primal.data.synthetic_actions), written to synthetic_dir
data_root: ""
synthetic_dir: data/raw/actions
synthetic_sizes: ${data.synthetic.sizes}   # smoke | cpu: clips per label of the embedded data
store_dir: data/prepared_actions   # the labelled clips, read and split (train/, test/)
data_report_dir: reports/adapt/data
prepare_data: true           # pipelines/adapt.py (re)prepares the labelled store first; DVC: stage prepare_actions does
test_fraction: 0.25
on_error: skip               # skip: bad files are reported | raise: stop at the first
gamma: 1.0                   # CFG scale at inference (0: the base model, 1: the adaptor); stored with the adaptor's config
# optimisation (the paper: lr 1e-4; action batch 16 for ~1000 epochs, target batch 256 for ~100 epochs)
lr: 1.0e-4
batch: {action: 16, target: 256}
steps: {action: 16000, target: 200000}   # ~1000 epochs of ~250 windows / batch 16; ~100 epochs of AMASS (set for your data)
batch_size: ${adapt.batch.${adapt.control}}
max_steps: ${adapt.steps.${adapt.control}}
ema_decay: 0.999
ema_start_frac: 0.05
ckpt_every: 1000
log_every_n_steps: 25
resume: true
variant: ${adapt.method}_${adapt.control}
ckpt_dir: checkpoints/adapt/${adapt.variant}
out_dir: models/adapt/${adapt.variant}
report_dir: reports/adapt/${adapt.variant}
