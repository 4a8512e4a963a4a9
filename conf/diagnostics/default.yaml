# The diagnostics (primal.diagnostics; not the perceptual study of conf/study): measured answers to why the
# models do what they do. Each writes reports/diagnostics/<name>/; the protocol settings they share (seed, store,
# models, metrics, the CBG goals) come from conf/eval. conf/profile/{smoke,cpu}.yaml shrink them under `diagnostics:`.
defaults:
  - /sampler/free_motion@fidelity.sampler   # the pipeline row's temperature: the motor model's (conf/sampler/free_motion.yaml)

cbg_weights:                 # stage cbg_weights: CBG control errors vs weight and K (same goals as eval.cbg)
  models: [incontext_15f, adaln_15f]
  num_steps: [10, 50]        # K
  w_move: [0.0, 12.5, 25.0, 50.0, 100.0]   # 0 = unguided; 50 = the release
  facing_ratio: 0.5          # w_facing = facing_ratio x w_move (the release: 25 / 50)
  out_dir: reports/diagnostics/cbg_weights

cbg_long:                    # stage cbg_long: CBG over 8 s, errors at the end (pipelines/cbg_long.py)
  models: [incontext_15f, adaln_15f]
  num_frames: 240
  window_frames: 30          # control errors over the last second
  directions_deg: [90, 180, 270]
  modes: [gradient, projection]
  out_dir: reports/diagnostics/cbg_long

fidelity:                    # stage fidelity: why rollouts lose speed or jitter (pipelines/fidelity.py)
  model: incontext_15f       # the pipeline's model (the profile's training recipe)
  compare_models: []         # "training recipe" rows, each its own pretrained variant: none in the default DAG (their
                             # three pretrainings are diagnostics/dvc.yaml's, `dvc repro diagnostics/dvc.yaml`: the
                             # same network trained on raw states, as released; with the FK terms unscaled on
                             # standardised states; and with the lr decayed to 0 by a cosine)
  rows: [training_budget, sampler_steps, spacing, temperature, post_processing, seed_velocity, exposure]
                             # the rows after the pipeline's (primal.diagnostics.rows.ROW_KINDS); the default DAG's stage
                             # runs the first and the temperature rows, diagnostics/dvc.yaml's fidelity_causes the others
  steps_model: incontext_15f # whose steps/ checkpoints (train.keep_steps) give the training-budget rows
  subsets: null              # initial states per test subset; null: the realism protocol's (eval.realism.subsets)
  num_frames: 240            # 8 s
  num_steps: ${sampler.num_steps}
  sweep_steps: [5, 10, 20, 50]
  spacing_steps: 10          # the spacing row: trailing vs linspace differ only for K < T
  temperatures:              # sampler rows with x the noise of the early steps (primal.diffusion.sampler), against the
    - {temperature: 1.0, temperature_from_t: 0}    # pipeline's: plain DDPM (the paper's sampler), and more noise:
    - {temperature: 2.0, temperature_from_t: 25}   # does the start mode come back, and at what cost? (also seeds
                                                   # real clips)
  num_betas: ${body.num_betas}
  still_seeds: 192           # restarts: one segment from this many still moments of the test data (pipeline and recipe rows)
  steady_walks: 48           # paces: this many moments after a steady walk of the test data (in turn from each pace of
                             # primal.diagnostics.paces.PACE_BINS) continued for num_frames (the same rows)
  out_dir: reports/diagnostics/fidelity

runtimes:                    # diagnostics/dvc.yaml stage runtimes: the protocols on each runtime (pipelines/runtimes.py)
  models: [incontext_15f, adaln_15f]
  protocols: [realism, impulses]
  runtimes: [torch, onnx-int8]   # the first is the reference the others are compared with
  spread_seeds: [1, 2]         # the reference also at these seeds: the spread its measures have between seeds
  out_dir: reports/diagnostics/runtimes

real_seeds:                  # pipelines/real_seeds.py (NOT a DVC stage: the clips lie outside the repository): the
                             # fidelity rows that seed from real data (pipeline, recipes, temperatures) continue real clips
  clips_dir: ../shared/data/mocap   # real clips to seed from (relative to the repository root); absent: nothing is written
  clips: [amass-smplh/human_body_prior_amass_sample.npz, bvh/deep-motion-editing_example.bvh,   # every walk among
          bvh/xia_neutral_01_000.bvh, bvh/xia_neutral_16_000.bvh, bvh/xia_angry_13_000.bvh,  # the shared clips
          bvh/xia_sexy_01_000.bvh]
  seed_frame: 10             # first of the two seed frames (30 fps)
  seed_sweep: 8              # and continuations from this many seed frames spread over each clip
  seed_draws: 4              # noise draws from each swept seed frame (the targets' shares rest on sweep x draws per clip)
  num_frames: ${diagnostics.fidelity.num_frames}
  num_betas: ${diagnostics.fidelity.num_betas}
  out_dir: reports/diagnostics/real_seeds   # real_seeds.{md,csv,tex,json} and manifest.json (sha256 of clips, checkpoints)

corpus_coverage:             # pipelines/corpus_coverage.py (NOT a DVC stage: the clips lie outside the repository): how far the
                             # training corpus is from real motion. Per body joint, the share of real-clip frames inside the
                             # corpus's rotation range (the data report's `corpus`, primal.data.prepare.RANGE_DEFINITION), and
                             # each frame's nearest-training-pose distance, real clips vs the test split
  clips_dir: ${diagnostics.real_seeds.clips_dir}   # the real clips (relative to the repository root); absent: nothing is written
  clips: null                # null: every motion file below clips_dir that the readers read (.npz, .smpl, .bvh); or a list
  target: 0.95               # a joint passes when at least this share of the real frames lies inside its range
  max_poses: ${eval.ard.max_poses}    # the nearest-training-pose reference: PoseManifold over these (seeded) training poses,
  candidates: ${eval.ard.candidates}  # as the ARD's
  out_dir: reports/diagnostics/corpus_coverage   # coverage.{md,csv,json} and manifest.json (sha256 of clips and stores)
