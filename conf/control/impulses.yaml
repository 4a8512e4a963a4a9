# Induced impulses (docs/control.md): velocity perturbations added to the seed's joint velocities in the
# canonical frame of the first segment (x left, y up, z forward), first segment only.
# Each impulse is a list of terms {joints, velocity, unit}; joints are indices 0..21 or SMPL-X
# joint names (primal.body.skeleton.JOINT_NAMES); unit is m/frame (the release) or m/s.
# These five are the release's settings; the paper text says kicks come from an UPWARD impulse,
# the release uses forward: define your own (e.g. left_kick_up) next to them.
impulses:
  left_kick:
    - {joints: [4, 7], velocity: [0.0, 0.0, 0.5], unit: m/frame}
  right_kick:
    - {joints: [5, 8], velocity: [0.0, 0.0, 0.5], unit: m/frame}
  run_forward:
    - {joints: [0, 12, 16, 17], velocity: [0.0, 0.0, 0.5], unit: m/frame}
  flip_back:
    - {joints: [15], velocity: [0.0, 0.0, -1.0], unit: m/frame}
  roll_forward:
    - {joints: [15, 16, 17, 18, 19], velocity: [0.0, -0.5, 0.5], unit: m/frame}
