"""ASR and ANCR of real mocap clips (../shared/data/mocap; skipped when absent): the ground truth
every generated number is read against.

Each clip is read with ``load_motion`` (Y-up, 30 fps) and posed with the licence-free
``MannequinBody`` (SMPL-H clips get zero betas, as the reader does). The floor is then put at the
clip's lowest joint over all frames (min over frames of the lowest of the 22 joints -> height 0):
the SMPL-H fits ride about 4-6 cm low on the SMPL-X skeleton and the .smpl clips about 7-8 cm
high, so without this the contact threshold (5 cm) would be measured against the wrong floor.

Measured (PRIMAL ASR, docs/evaluation.md thresholds): the quiet standing and static clips score 0; the real
walking clip (``human_body_prior_amass_sample``, walking with a turn, the last 2 s backwards)
scores about 0.25: its terminal-swing foot passes 3-5 cm over the floor at 1-3 m/s while the
stance foot pivots at 0.15-0.3 m/s during the turn. docs/evaluation.md states this range for real walking
("0.0-0.26 with joint-based contact"), so the bound for walking is 0.3, not 0.1.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from primal.data.loading import load_motion
from primal.eval.metrics import MetricConfig, ancr, asr, asr_gmd

WALK = "amass-smplh/human_body_prior_amass_sample.npz"
STILL = ("amass-smplh/ACCAD_Female1General_A1_Stand_poses.npz", "amass-smplh/nghorbani-amass_amass_sample.npz",
         "smplx/smplcodec_avatar.smpl")
CLIPS = (WALK, *STILL, "amass-smplh/nghorbani-amass_dmpl_sample.npz", "smplx/jumping-jacks.smpl")


def clip_joints(path, body) -> np.ndarray:
    """World joints (T, 22, 3) at 30 fps with the clip's lowest joint (over all frames) at height 0."""
    m = load_motion(path, body, fps=30.0)
    with torch.no_grad():
        j = body.joints(torch.from_numpy(np.asarray(m.betas, np.float32)), torch.from_numpy(m.transl),
                        torch.from_numpy(m.root_orient), torch.from_numpy(m.body_pose)).numpy().astype(np.float64)
    j[..., 1] -= j[..., 1].min()
    return j


@pytest.fixture(scope="module")
def clips(mocap_dir, body):
    missing = [c for c in CLIPS if not (mocap_dir / c).is_file()]
    if missing:
        pytest.skip(f"mocap clips missing under {mocap_dir}: {missing}")
    return {c: clip_joints(mocap_dir / c, body) for c in CLIPS}


def test_real_clips_do_not_collide(clips):
    for name, j in clips.items():
        assert ancr(j).mean == 1.0, name


def test_ancr_sees_a_floor_that_is_too_high(clips):
    j = clips[WALK].copy()
    j[..., 1] -= 0.06  # the same clip 6 cm into the floor: the lowest joints now collide
    assert ancr(j).mean < 1.0


def test_walking_clip_skates_little_and_still_clips_not_at_all(clips):
    walk = asr(clips[WALK]).mean
    assert 0.0 < walk < 0.3  # docs/evaluation.md: real walking 0.0-0.26 with joint-based contact
    for name in STILL:
        assert asr(clips[name]).mean < 0.1, name
        assert asr_gmd(clips[name]).mean < 0.1, name


def test_asr_thresholds_come_from_the_config(clips):
    j = clips[WALK]
    strict = asr(j, MetricConfig(skate_speed=10.0)).mean   # nothing moves at 10 m/s
    loose = asr(j, MetricConfig(contact_height=0.2)).mean   # more frames count as contact
    assert strict == 0.0 and loose >= asr(j).mean
