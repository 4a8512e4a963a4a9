# Primary config of pipelines/classifier.py: the root config plus the classifier group
# (docs/adaptation.md#r-precision). The group comes first so that the profile's `classifier:`
# block (merged inside `config`) overrides its sizes.
defaults:
  - classifier: default
  - config
  - _self_
