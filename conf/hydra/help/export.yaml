# `windowcount export --help`: only the keys export uses.
app_name: windowcount export
header: |
  windowcount export: write a checkpoint as a shippable model file
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount export [key=value ...]

  Keys:
    ckpt=PATH                  a train.py .ckpt or a .safetensors, or a shipped model by name
                               (default model: ${paths.default_model}, in ${paths.checkpoint_dir}); required,
                               a bare PATH works too
    out=PATH                   output file; NAME.yaml (its model config) is written beside it (required)
    format=safetensors|onnx    float16 safetensors + yaml, or an ONNX graph of the network (default: ${format})
    onnx.long_side=384         ONNX: the input size the graph is traced at, dynamic height/width (default: ${onnx.long_side})
    onnx.weights=float16       ONNX: float16 or float32 initializers (default: ${onnx.weights})

  Examples:
    windowcount export ckpt=outputs/train/RUN/checkpoints/last.ckpt out=checkpoints/my_model
    windowcount export ckpt=MODEL.safetensors out=model.onnx format=onnx
    windowcount export window_detector.safetensors out=my_copy.onnx format=onnx

  ${hydra.help.footer}
