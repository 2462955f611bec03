# Post-processing switched off: the PostProcessor returns its input unchanged.
defaults:
  - default
  - _self_

enabled: false
