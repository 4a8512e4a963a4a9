"""The embedded default dataset: procedurally generated, AMASS-layout SMPL-X N motion files.

THESE DATA ARE SYNTHETIC. They exist so that the whole pipeline (prepare -> train -> rollout ->
evaluate -> tables) runs anywhere, offline, with no licensed download. They are not motion
capture: every table produced from them measures the code path, not the method. Real results need
AMASS (https://amass.is.tue.mpg.de), read by the same reader from the same folder layout.

What is written
---------------
``<out_dir>/<Subset>/<subject>/<kind>_<idx>_stageii.npz`` with exactly the keys of an AMASS SMPL-X N
file: ``poses`` (T, 165) (root 0:3, body 3:66, jaw 66:69, eyes 69:75, hands 75:165; non-body zeros),
the split keys ``root_orient`` ``pose_body`` ``pose_hand`` ``pose_jaw`` ``pose_eye``, ``trans``,
``betas`` (16,), ``num_betas``, ``gender`` ('neutral'), ``surface_model_type`` ('smplx') and
``mocap_frame_rate`` (30, 60, 100 or 120: each file is generated at its own rate, so readers
exercise their resampling). Like raw AMASS the files are Z-up: motions are made in the project's
Y-up world (x left, y up, z forward of a body facing +z) and written through
:func:`primal.data.coords.yup_to_zup` with the pelvis rest P(beta) of the body model.
Training subsets borrow real AMASS names (``CMU``, ``BMLmovi``, ``ACCAD``); ``HumanEva`` and ``SFU``
hold the held-out test sequences, as in the paper. A ``synthetic_manifest.json`` at the root lists
every file with its kind, frame rate, betas and timed segments (requested speeds, turn rates, jumps);
readers ignore it (it is not a motion file).

How the motions are made
------------------------
Per frame, a planner gives a requested speed, heading rate, walk/run blend, direction (forwards or
backwards) and an idle weight (segments such as idle -> walk -> turn -> stop -> step back -> run -> jump,
of random lengths and speeds, smoothly joined; the gait turns round only while standing). A gait phase drives
periodic joint-angle curves (hips, knees, feet, pelvis, spine, counter-swinging arms) whose amplitude
grows with speed; the cadence and amplitude are chosen per sequence (its own gait style) from a
one-cycle calibration of the stride length the subject's legs produce, so the walked speed matches the
requested one. A posture layer (``posture``) adds per-sequence and drifting offsets on every joint. Ankles are
solved analytically so each foot has a prescribed pitch and the heading's yaw (feet flat in stance,
heel strike, toe-off). Forward kinematics (batched over frames) then gives the joints at zero
translation, and the translation is derived, not invented:
- horizontally, the stance foot (joints 10/11) is pinned: the root moves by minus the carrying
  foot's displacement, so stance feet do not skate; in double support the foot down last carries
  and a two-bone IK (hip + knee) holds the trailing foot where it stands until toe-off; in the air
  the root moves at the requested (running) or jump velocity;
- vertically, the lowest virtual sole point (heel, ball, toe under joints 7/8/10/11; the sole is
  1.7 cm below the foot joint) touches y = 0 while a foot is in contact, so nothing penetrates the
  floor; flight phases (running, jumps) follow a parabola under g = 9.81 between take-off and landing.
Idle standing adds slow sway, weight shifts (legs tilting in parallel, the loaded foot pinned) and
looking around. Jumps crouch, push off, fly ballistically (0.38-0.55 s) and land with absorption.
Known simplifications: the trailing foot of a fast walk (> ~1.5 m/s) may leave the floor a little
early (the IK runs out of leg), and a landing foot can hover up to a few cm for the first frames of
double support; turning walkers lose ~5% of the requested speed.
Body shapes: betas ~ N(0, 0.7^2) per subject (first 10; the 6 extra SMPL-X betas are zero); the cpu
profile has 30 subjects per subset.

Everything is deterministic for a seed (numpy ``Generator`` streams derived from the seed, subset
and index; no global random state), and fast: the ``cpu`` profile's 3.6 h generate in minutes on one core.

Modules
-------
``common`` (subsets, kinds, profiles, the plan and clip records, rotations), ``plans`` (the timed
segments of each kind), ``controls`` (stride calibration and the per-frame driving signals),
``gait`` (gait curves), ``posture`` (the posture layer), ``pose`` (joint rotations, FK, soles, contacts), ``contacts`` (translation
and the trailing-leg IK), ``shapes`` (betas, rest joints), ``sequence`` (one clip) and ``dataset``
(AMASS members, the files and their manifest). This package's public names are exported here.
"""
from __future__ import annotations

from primal.data.synthetic.common import (FRAME_RATES, KINDS, MANIFEST_NAME, MIN_SECONDS, PROFILES, TEST_SUBSETS,
                                          TRAIN_SUBSETS, Segment, SyntheticProfile, SyntheticSequence)
from primal.data.synthetic.dataset import amass_arrays, generate_dataset
from primal.data.synthetic.sequence import generate_sequence
from primal.data.synthetic.shapes import sample_betas

__all__ = [
    "FRAME_RATES", "KINDS", "MANIFEST_NAME", "MIN_SECONDS", "PROFILES", "SyntheticProfile", "SyntheticSequence",
    "Segment", "TEST_SUBSETS", "TRAIN_SUBSETS", "amass_arrays", "generate_dataset", "generate_sequence",
    "sample_betas",
]
