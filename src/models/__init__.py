"""The window detector: backbones + heads (network), codec (targets and decoding), losses,
LightningModule, and the inference API ``src.models.detector.WindowDetector``."""
