# windowcount export ckpt=PATH out=PATH [format=safetensors|onnx] [+codec.KEY=VALUE ...]
# A train.py checkpoint (or a shipped .safetensors) as a shippable model file + its config yaml.
defaults:
  - paths: default
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: export

task_name: export
ckpt: ???               # a Lightning .ckpt from train.py, or a .safetensors (+ yaml) to re-export
out: ???                # output path; the model config NAME.yaml is written beside it
format: safetensors     # safetensors (float16 state dict) | onnx (the graph of the onnxruntime / openvino backends)
codec: {}               # decoding keys written into NAME.yaml over the checkpoint's, e.g. +codec.center_threshold=0.1 (the plus: a new key)
                        #   (choices made on a val split after training, benchmarks/decoder_sweep.py); safetensors only
onnx:
  long_side: 384        # input size the graph is traced at (height and width stay dynamic)
  opset: 17
  weights: float16      # float16 (initializers stored as float16 behind a Cast: lossless for float16 weights, half the size) | float32

hydra:
  output_subdir: null   # writes only `out` and its yaml
  run:
    dir: .
