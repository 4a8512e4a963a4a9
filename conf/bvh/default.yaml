# How BVH files map onto the SMPL-X body (primal.data.bvh). Built in: CMU, Mixamo, 100STYLE and
# LAFAN1 joint names. Any other skeleton: a YAML file of `BVH joint name: SMPL-X joint name` lines
# naming all 22 body joints (pelvis, left_hip, ..., right_wrist; docs/data.md#bvh):
#   bvh.joint_map=path/to/map.yaml
joint_map: null
