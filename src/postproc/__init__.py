"""Post-processing of one frame: template matching of detected windows along their storey + NMS."""
from src.postproc.nms import merge
from src.postproc.pipeline import PostProcessor
from src.postproc.template_match import match_templates

__all__ = ["PostProcessor", "match_templates", "merge"]
