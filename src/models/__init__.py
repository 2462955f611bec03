"""The window detector: backbones + heads (network), codec (targets and decoding), losses,
LightningModule, and the inference API ``windowcount.models.detector.WindowDetector``."""
