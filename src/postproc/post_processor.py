"""Post-processing of one frame: template matching along storeys, then merge (NMS).

Built from ``conf/postproc/*.yaml`` with ``hydra.utils.instantiate``; call it as
``postproc(image, detections) -> Detections``. One frame, no sequence context, so it runs on
single photos as well as on video frames.
"""
from __future__ import annotations

import logging
from typing import Sequence

import numpy as np

from windowcount.postproc.nms import merge
from windowcount.postproc.template_match import MatchStats, match_templates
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

    def __init__(
        self,
        enabled: bool = True,
        angles: Sequence[float] = (-2.5, 0.0, 2.5),
        match_threshold: float = 0.65,
        nms_iou: float = 0.3,
        max_overlap: float = 0.5,
        padding: float = 0.15,
        min_template_size: int = 4,
        strip_margin: float = 0.25,
        scales: Sequence[float] = (1.0,),
        peak_window: float = 1.0,
        match_side: int = 32,
        max_candidates_per_template: int = 200,
        known_iou: float | None = 0.5,
        refine_side: int = 64,
        templates_per_storey: int = 0,
        min_contrast: float = 0.0,
        workers: int = 1,
    ) -> None:
        if not 0.0 < float(nms_iou) <= 1.0:
            raise ValueError(f"postproc.nms_iou must be in (0, 1], got {nms_iou}")
        if not -1.0 <= float(match_threshold) <= 1.0:
            raise ValueError(f"postproc.match_threshold must be in [-1, 1] (TM_CCOEFF_NORMED), got {match_threshold}")
        if float(min_contrast) < 0:
            raise ValueError(f"postproc.min_contrast must be >= 0, got {min_contrast}")
        if padding < 0 or strip_margin < 0:
            raise ValueError(f"postproc.padding and strip_margin must be >= 0, got {padding}, {strip_margin}")
        if any(float(s) <= 0 for s in scales):
            raise ValueError(f"postproc.scales must be > 0, got {list(scales)}")
        if int(workers) < 1:
            raise ValueError(f"postproc.workers must be >= 1 (threads matching templates at once), got {workers}")
        self.enabled = bool(enabled)
        self.match_kwargs = dict(
            angles=[float(a) for a in angles],
            match_threshold=float(match_threshold),
            padding=float(padding),
            min_template_size=int(min_template_size),
            strip_margin=float(strip_margin),
            scales=[float(s) for s in scales],
            peak_window=float(peak_window),
            match_side=int(match_side),
            max_candidates_per_template=int(max_candidates_per_template),
            known_iou=None if known_iou is None else float(known_iou),
            refine_side=int(refine_side),
            templates_per_storey=int(templates_per_storey),
            min_contrast=float(min_contrast),
            workers=int(workers),
        )
        self.nms_iou = float(nms_iou)
        self.max_overlap = float(max_overlap)
        self.last_stats = MatchStats()

    def match(self, image: np.ndarray, detections: Detections) -> Detections:
        """Template candidates only (before merging), for inspection and tests."""
        self.last_stats = MatchStats()
        return match_templates(image, detections, stats=self.last_stats, **self.match_kwargs)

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
                skipped, len(detections), st.skipped_small, self.match_kwargs["min_template_size"],
                st.skipped_flat, st.skipped_invalid,
            )
        return merge(detections, candidates, self.nms_iou, self.max_overlap)
