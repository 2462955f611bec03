"""Post-processing of one frame: template matching of detected windows along their storey + NMS."""
from windowcount.postproc.nms import merge
from windowcount.postproc.post_processor import PostProcessor
from windowcount.postproc.template_match import match_templates

__all__ = ["PostProcessor", "match_templates", "merge"]
