# A few small synthetic flights generated on first use (seconds, no dataset needed): what
# experiment=smoke trains on by default, so an install can be checked with nothing downloaded.
defaults:
  - synthetic
  - _self_

num_sequences: {train: 2, val: 1, test: 1}
generator:
  flight: {max_frames: 6, camera: {width: 320, height: 240, fx: 307.0, fy: 307.0}}
  procedural: {storeys: [2, 4], px_per_m: 40.0}
