"""Post-processing of one frame: template matching along storeys, then merge (NMS).

Built from ``conf/postproc/*.yaml`` with ``hydra.utils.instantiate``; call it as
``postproc(image, detections) -> Detections``. One frame, no sequence context, so it runs on
single photos as well as on video frames.
"""
from __future__ import annotations

import logging
from dataclasses import fields
from typing import Any

import numpy as np

from windowcount.postproc.nms import merge
from windowcount.postproc.template_match import MatchSettings, MatchStats, match_templates
from windowcount.structures import Detections

log = logging.getLogger(__name__)


class PostProcessor:
    """Recovers windows the detector missed by matching the detected ones along their storey.

    Input windows keep their source and score and are all kept (they win ties); new windows
    have source ``"template"`` and their match score. ``enabled=False`` returns the input as is.
    ``last_stats`` holds the counts of the latest call (templates used, skipped, candidates).
    ``workers`` > 1 matches a frame's templates in that many threads (same result, less wall time
    where cores are free).
    """

    def __init__(self, enabled: bool = True, nms_iou: float = 0.3, max_overlap: float = 0.5, **match: Any) -> None:
        """``match``: the template search's keys (:class:`MatchSettings`; what a key left out is,
        conf/postproc/default.yaml says too)."""
        if not 0.0 < float(nms_iou) <= 1.0:
            raise ValueError(f"postproc.nms_iou must be in (0, 1], got {nms_iou}")
        unknown = sorted(set(match) - {f.name for f in fields(MatchSettings)})
        if unknown:
            raise TypeError(f"postproc: unknown key(s) {unknown}; the keys are enabled, nms_iou, max_overlap and "
                            f"{', '.join(f.name for f in fields(MatchSettings))}")
        self.enabled = bool(enabled)
        self.settings = MatchSettings(**match)
        self.nms_iou = float(nms_iou)
        self.max_overlap = float(max_overlap)
        self.last_stats = MatchStats()

    def match(self, image: np.ndarray, detections: Detections) -> Detections:
        """Template candidates only (before merging), for inspection and tests."""
        self.last_stats = MatchStats()
        return match_templates(image, detections, self.settings, stats=self.last_stats)

    def __call__(self, image: np.ndarray, detections: Detections) -> Detections:
        if not self.enabled:
            return detections
        candidates = self.match(image, detections)
        st = self.last_stats
        skipped = st.skipped_small + st.skipped_flat + st.skipped_invalid
        if skipped:
            log.warning(
                "postproc: %d of %d windows not used as templates (%d smaller than %d px, %d without texture, "
                "%d outside the frame or not finite)",
                skipped, len(detections), st.skipped_small, self.settings.min_template_size,
                st.skipped_flat, st.skipped_invalid,
            )
        return merge(detections, candidates, self.nms_iou, self.max_overlap)
