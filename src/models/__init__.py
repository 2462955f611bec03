"""The window detector: backbones and heads (``network``), losses, the LightningModule, model
files (``checkpoint``, ``onnx_file``, the backends) and the inference API
``windowcount.models.detector.WindowDetector``. The codec that encodes training targets and
decodes windows sits one floor below, in ``windowcount.codec``, shared with the datasets."""
