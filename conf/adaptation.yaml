# Primary config of pipelines/adapt.py: the root config plus the adaptation group (docs/adaptation.md).
defaults:
  - config
  - adapt: default
  - _self_
