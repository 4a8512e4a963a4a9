# The user's SMPL-X model file through the smplx package (16 betas): body=smplx body.model_path=...
kind: smplx
model_path: ???
num_betas: 16
