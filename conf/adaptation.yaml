# Primary config of pipelines/{prepare_actions,adapt}.py: the adaptation group, then the root config
# (whose profile, composed after it, shrinks the adaptation sizes; docs/adaptation.md).
defaults:
  - adapt: default
  - config
  - _self_
