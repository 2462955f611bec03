"""Depth from parallax: how far each detected window is from the camera, from its own track across
the climb (pure functions over arrays).

A point on the facade plane maps to the same place on the plane in every frame. A point at
distance D' when the plane is mapped at distance D moves on the plane as the camera climbs, by
``s = 1 - D / D'`` metres per metre of height: set back (a recessed balcony, a corridor opening,
a neighbour behind) it moves up with the camera (s > 0), standing out it moves down. A cluster of
the merge cannot measure this when the boxes of several such windows slide through one another's
places (a neighbour's window grid mapped at the facade's distance); a *track* can: a window's
boxes linked from frame to frame (a step of the climb moves them a fraction of their size), each
track's slope fitted by least squares over its frames (bottom and top edges with intercepts of
their own, a side cut by the image border left out).

The facade's own drift (a depth or height error grows with height) is a robust line of the
tracks' slopes against their height. A window (all its boxes, with each frame's error taken out)
off that line by more than ``margin_m`` in depth, ``z`` standard errors and ``outlier_mads``
MADs of the facade's windows is off the facade plane (:func:`cluster_depths`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windowcount.geometry import box_iou
from windowcount.mapping.grouped import group_medians

__all__ = ["ClusterDepths", "cluster_depths", "Tracks", "ParallaxParams", "link_tracks", "track_slopes", "frame_corrections", "facade_trend", "parallax_depths"]


@dataclass
class ParallaxParams:
    """The off-plane rule by depth from parallax (keys of the ``mapping`` group, ``parallax_*``)."""

    margin_m: float = 1.0  # a window this much farther or nearer than the facade is off the plane ...
    z: float = 3.0  # ... and this many standard errors off the facade's drift (tracks: the same z)
    outlier_mads: float = 3.5  # ... and this many MADs off the facade's windows' drifts
    window_min_boxes: int = 6  # a window's depth needs this many boxes ...
    window_min_span_m: float = 1.5  # ... over this much camera height
    track_margin_m: float = 2.0  # a track this much off the facade is flagged (Tracks.off_plane, a diagnostic)
    min_boxes: int = 4  # a track needs this many boxes ...
    min_span_m: float = 1.0  # ... over this much camera height
    link_iou: float = 0.3  # boxes of frames 1-2 apart on the plane join one track above this IoU
    trend_tolerance: float = 0.1  # tracks this far (slope) off the facade's line are left out of its fit
    max_gradient: float = 0.03  # the facade's drift changes by at most this per metre of height


@dataclass
class Tracks:
    """Per box (M,) its track (-1: none); per track (T,) slope, its standard error, boxes, span,
    mean height on the plane, the residual off the facade's drift and the depth it means."""

    track_of: np.ndarray  # (M,)
    slope: np.ndarray  # (T,) plane drift per metre of camera height
    stderr: np.ndarray  # (T,) NaN where unmeasured
    boxes: np.ndarray  # (T,) boxes in the track
    span_m: np.ndarray  # (T,) camera height covered
    height_m: np.ndarray  # (T,) mean plane height of the track's boxes
    residual: np.ndarray  # (T,) slope - the facade's drift at its height
    depth_m: np.ndarray  # (T,) distance from the camera (NaN where unmeasured or beyond the horizon)
    offset_m: np.ndarray  # (T,) depth_m - the facade plane's distance there (+: behind the facade)
    off_plane: np.ndarray  # (T,) bool
    facade_depth_m: float  # the facade plane's distance from the camera path (the tracks' fit; NaN: none measured)
    correction: np.ndarray  # (M,) each box's share of its frame's own error, taken out of its plane height
    trend: np.ndarray  # (2,) the facade's drift against height (gradient, intercept)


def link_tracks(plane: np.ndarray, frame: np.ndarray, iou_threshold: float = 0.3, max_gap: int = 2) -> np.ndarray:
    """(M,) track id of every plane box: each box linked to at most one box of the next frames
    (gap 1 first, then up to ``max_gap``), the pairs of highest IoU first, above ``iou_threshold``.
    A loop over frames, each a small IoU matrix."""
    plane = np.asarray(plane, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    m = len(plane)
    nxt = np.full(m, -1, np.int64)
    has_prev = np.zeros(m, bool)
    if m == 0:
        return np.zeros(0, np.int64)
    valid = np.isfinite(plane).all(1)
    n_frames = int(frame.max()) + 1
    members = [np.flatnonzero((frame == f) & valid) for f in range(n_frames)]
    for gap in range(1, max_gap + 1):
        for f in range(n_frames - gap):
            a = members[f][nxt[members[f]] < 0]
            b = members[f + gap][~has_prev[members[f + gap]]]
            if len(a) == 0 or len(b) == 0:
                continue
            iou = box_iou(plane[a], plane[b])
            ia, ib = np.nonzero(iou > iou_threshold)
            if len(ia) == 0:
                continue
            order = np.argsort(-iou[ia, ib], kind="stable")
            used_a, used_b = np.zeros(len(a), bool), np.zeros(len(b), bool)
            for i, j in zip(ia[order], ib[order]):  # a few candidate pairs per frame
                if used_a[i] or used_b[j]:
                    continue
                used_a[i] = used_b[j] = True
                nxt[a[i]] = b[j]
                has_prev[b[j]] = True
    track = np.full(m, -1, np.int64)
    heads = np.flatnonzero(valid & ~has_prev)
    track[heads] = np.arange(len(heads))
    cur = heads
    while len(cur):  # follow every chain one step at a time (as many steps as the longest track)
        step = nxt[cur]
        go = step >= 0
        track[step[go]] = track[cur[go]]
        cur = step[go]
    return track


def track_slopes(plane: np.ndarray, cut: np.ndarray, camera_h: np.ndarray, frame: np.ndarray, track: np.ndarray,
                 correction: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per track (T,): the least-squares slope of its boxes' plane heights (less their frame's
    ``correction`` (M,)) against camera height (bottom and top edges, each with its own
    intercept, an edge cut by the border left out), its standard error, the number of boxes, the
    camera height span and the mean plane height; and per box (M,) its mean residual off its
    track's line (NaN where it has no edge in a fit)."""
    t = int(track.max()) + 1 if len(track) and track.max() >= 0 else 0
    m = len(track)
    ok = track >= 0
    n_boxes = np.bincount(track[ok], minlength=t)
    h = np.asarray(camera_h, dtype=np.float64)[frame]
    lo, hi = np.full(t, np.inf), np.full(t, -np.inf)
    np.minimum.at(lo, track[ok], h[ok])
    np.maximum.at(hi, track[ok], h[ok])
    centre = 0.5 * (plane[:, 1] + plane[:, 3])
    mean_y = np.bincount(track[ok], centre[ok], t) / np.maximum(n_boxes, 1)
    off = np.zeros(m) if correction is None else np.asarray(correction, dtype=np.float64)
    # observations: (track, edge) groups; the slope is common to a track's two edges
    obs_i, obs_g = [], []
    for side in (1, 3):  # bottom, top of the facade box
        use = np.flatnonzero(ok & ~cut[:, side])
        obs_i.append(use)
        obs_g.append(track[use] * 2 + (side == 3))
    ii, gg = np.concatenate(obs_i), np.concatenate(obs_g)
    yy = np.concatenate([plane[obs_i[0], 1], plane[obs_i[1], 3]]) - off[ii]
    tt, hh = track[ii], h[ii]
    n_g = np.bincount(gg, minlength=2 * t).astype(np.float64)
    mh = np.bincount(gg, hh, 2 * t) / np.maximum(n_g, 1)
    my = np.bincount(gg, yy, 2 * t) / np.maximum(n_g, 1)
    dh, dy = hh - mh[gg], yy - my[gg]
    sxx = np.bincount(tt, dh * dh, t)
    sxy = np.bincount(tt, dh * dy, t)
    n_obs = np.bincount(tt, minlength=t).astype(np.float64)
    groups = (n_g.reshape(t, 2) > 0).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(sxx > 1e-9, sxy / sxx, np.nan)
        res = dy - np.nan_to_num(slope)[tt] * dh
        dof = n_obs - groups - 1
        var = np.bincount(tt, res * res, t) / np.where(dof > 0, dof, np.nan)
        se = np.sqrt(var / sxx)
        box_res = np.bincount(ii, res, m) / np.bincount(ii, minlength=m)
    return slope, se, n_boxes, np.where(hi >= lo, hi - lo, 0.0), mean_y, box_res


def frame_corrections(box_residual: np.ndarray, frame: np.ndarray, n_frames: int, usable: np.ndarray) -> np.ndarray:
    """(M,) what each frame's own error adds to its boxes' plane heights: the median residual of
    the frame's ``usable`` boxes off their tracks' lines (an attitude or height error shifts every
    window of a frame alike); 0 where a frame has none."""
    use = usable & np.isfinite(box_residual)
    med = np.nan_to_num(group_medians(frame[use], box_residual[use], n_frames)[0])
    return med[frame]


def facade_trend(slope: np.ndarray, height: np.ndarray, weight: np.ndarray, tolerance: float, max_gradient: float
                 ) -> np.ndarray:
    """(2,) the facade's drift against height, ``(gradient, intercept)``: a weighted line through
    the tracks' slopes, refitted without those more than ``tolerance`` off it; the gradient capped
    at ``max_gradient``; the weighted median alone with fewer than 3 tracks, 0 with none."""
    use = np.isfinite(slope) & (weight > 0)
    line = np.zeros(2)
    for _ in range(4):  # fit, leave out the far-off tracks (another plane), refit
        if use.sum() >= 3 and np.ptp(height[use]) > 1e-6:
            w = weight[use]
            grad = float(np.clip(np.polyfit(height[use], slope[use], 1, w=np.sqrt(w))[0], -max_gradient, max_gradient))
            r = slope[use] - grad * height[use]
            line = np.array([grad, _weighted_median(r, w)])
        elif use.any():
            line = np.array([0.0, _weighted_median(slope[use], weight[use])])
        keep = use & (np.abs(slope - np.polyval(line, height)) <= tolerance)
        if keep.sum() == use.sum() or keep.sum() < 1:
            break
        use = keep
    return line


def _weighted_median(v: np.ndarray, w: np.ndarray) -> float:
    o = np.argsort(v)
    c = np.cumsum(w[o])
    return float(v[o][np.searchsorted(c, 0.5 * c[-1])])


def parallax_depths(plane: np.ndarray, frame: np.ndarray, cut: np.ndarray, camera_h: np.ndarray, depth_m: float,
                    params: ParallaxParams = ParallaxParams()) -> Tracks:
    """Tracks of the plane boxes ``plane`` (M, 4) of frames ``frame`` (cut sides ``cut`` (M, 4)),
    mapped at ``depth_m``, the camera at heights ``camera_h`` (F,): each track's depth and whether
    it is off the facade plane."""
    plane = np.asarray(plane, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    cut = np.asarray(cut, bool).reshape(-1, 4)
    track = link_tracks(plane, frame, params.link_iou)
    corr = np.zeros(len(plane))
    if len(track) == 0 or track.max() < 0:  # no finite box: nothing to measure
        z = np.zeros(0)
        return Tracks(track, z, z, z.astype(np.int64), z, z, z, z, z, np.zeros(0, bool), float("nan"), corr, np.zeros(2))
    for _ in range(10):  # fit the tracks, take out each frame's own error, fit again (alternating: converges slowly)
        slope, se, n, span, mean_y, box_res = track_slopes(plane, cut, camera_h, frame, track, corr)
        long_enough = (track >= 0) & (n[np.maximum(track, 0)] >= 3)
        corr = corr + frame_corrections(box_res, frame, len(camera_h), long_enough)
        # offsets growing with height are a drift of the facade as a whole, not a frame's own error
        # (free frame offsets would take any of it): the corrections keep no line in height
        hb = np.asarray(camera_h, dtype=np.float64)[frame]
        if len(hb) >= 2 and np.ptp(hb) > 1e-9:
            corr = corr - np.polyval(np.polyfit(hb, corr, 1), hb)
    slope, se, n, span, mean_y, box_res = track_slopes(plane, cut, camera_h, frame, track, corr)
    measured = (n >= params.min_boxes) & (span >= params.min_span_m) & np.isfinite(slope) & np.isfinite(se)
    line = facade_trend(np.where(measured, slope, np.nan), mean_y, np.where(measured, n, 0).astype(np.float64),
                        params.trend_tolerance, params.max_gradient)
    trend = np.polyval(line, mean_y)
    resid = np.where(measured, slope - trend, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        facade_d = np.where(trend < 1.0, depth_m / (1.0 - trend), np.nan)  # the facade's distance at each track's height
        depth = np.where(measured & (slope < 1.0), depth_m / (1.0 - slope), np.nan)
    offset = depth - facade_d
    off = measured & (np.abs(resid) >= params.z * se) & (np.isnan(depth) | (np.abs(offset) >= params.track_margin_m))
    off &= np.isfinite(resid)
    on_weight = np.where(measured & ~off & np.isfinite(facade_d), n, 0).astype(np.float64)
    # not measured (no track on the facade): NaN, never the mapping's own distance passed back
    facade_depth = (float(np.sum(on_weight * np.nan_to_num(facade_d)) / on_weight.sum()) if on_weight.sum() > 0
                    else float("nan"))
    return Tracks(track, slope, se, n, span, mean_y, resid, depth, offset, off, facade_depth, corr, line)


@dataclass
class ClusterDepths:
    """Per window (cluster of the merge) (K,): its depth from parallax, its offset from the facade
    plane (+: behind), its boxes in the fit (``n_boxes``), whether it is off the plane; the facade plane's
    distance (None: not measured)."""

    depth_m: np.ndarray
    offset_m: np.ndarray
    n_boxes: np.ndarray
    off_plane: np.ndarray
    facade_depth_m: float | None

    @staticmethod
    def none(k: int) -> "ClusterDepths":
        nan = np.full(k, np.nan)
        return ClusterDepths(nan, nan.copy(), np.zeros(k, np.int64), np.zeros(k, bool), None)


def cluster_depths(tracks: Tracks, plane: np.ndarray, cut: np.ndarray, camera_h: np.ndarray, frame: np.ndarray,
                   labels: np.ndarray, k: int, sources: np.ndarray, depth_m: float, params: ParallaxParams = ParallaxParams()
                   ) -> ClusterDepths:
    """Each window's depth from all its boxes at once: the slope of their plane heights (less their
    frames' own errors, as the tracks measured them) against camera height, off the facade's
    drift at its height. Off the plane when that is beyond ``params.z`` standard errors, the depth
    it means is ``params.margin_m`` or more from the facade's and it is ``params.outlier_mads``
    MADs off the facade's windows (``window_min_boxes`` boxes over ``window_min_span_m`` of climb
    needed). A window with a box a person added (source ``user``) is never off the plane."""
    src = np.asarray(sources).astype(str)
    lab = np.asarray(labels, dtype=np.int64)
    if k == 0:
        return ClusterDepths.none(0)
    slope, se, n, span, mean_y, _ = track_slopes(plane, cut, camera_h, frame, np.where(lab >= 0, lab, -1), tracks.correction)
    pad = max(k - len(slope), 0)  # windows after the last labelled box: no boxes
    slope, se, n, span, mean_y = (np.r_[v, np.full(pad, np.nan if v.dtype.kind == "f" else 0)] for v in (slope, se, n, span, mean_y))
    measured = ((n >= params.window_min_boxes) & (span >= params.window_min_span_m) & np.isfinite(slope)
                & np.isfinite(se))
    trend = np.polyval(tracks.trend, mean_y)
    resid = np.where(measured, slope - trend, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        facade_d = np.where(trend < 1.0, depth_m / (1.0 - trend), np.nan)
        depth = np.where(measured & (slope < 1.0), depth_m / (1.0 - slope), np.nan)
    offset = depth - facade_d
    user = np.zeros(k, bool)
    u = (lab >= 0) & (src == "user")
    user[lab[u]] = True
    # an outlier among the facade's own windows too: attitude errors give whole rows a drift of
    # their own, which a window shares with its neighbours; a set-back opening does not
    spread, centre = 0.0, 0.0  # too few windows to compare with: the margin and z alone
    if measured.sum() >= 5:
        r = resid[measured]
        spread = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        centre = float(np.median(r))
    outlier = np.abs(np.nan_to_num(resid) - centre) >= params.outlier_mads * spread
    off = measured & (np.abs(resid) >= params.z * se) & (np.isnan(depth) | (np.abs(offset) >= params.margin_m)) & outlier & ~user
    fd = float(tracks.facade_depth_m)
    return ClusterDepths(np.where(measured, depth, np.nan), np.where(measured, offset, np.nan), n.astype(np.int64), off,
                         fd if np.isfinite(fd) else None)
