"""Synthetic UAV facade flights with exact ground truth: the toolkit's embedded default data.

Pure API (no files)::

    cfg = GeneratorConfig()                       # or generator_config({...overrides...})
    rng = np.random.default_rng(0)
    facade = generate_facade(rng, cfg.facade)     # procedural facade (texture + window boxes)
    flight = render_flight(facade, cfg.flight, rng, cfg.render, flight_id="f0")
    write_flight(flight, "out/f0")                # images/, myfile.txt, csv, yaml, json

CLI (Hydra, ``conf/synthetic.yaml``)::

    windowcount synthesize out=DIR sequences=N seed=S [facade=procedural|cmp|spb|labelmefacade] \
        [flight.attitude_mode=gimbal] [procedural.storeys=[3,6]] [...]

writes ``DIR/flight_0000 ... flight_{N-1}``; the same seed gives the same bytes. Layout of a
flight folder and the meaning of every truth key: ``docs/synthetic.md``.

Facade sources: ``procedural`` (painted here) or a photo of a real facade dataset used as a flat
texture, ``cmp`` (rectified, every window labelled), ``spb`` or ``labelmefacade`` (street photos
with many windows unlabelled: their flights carry ``complete_labels: false``). The photo dataset
is handed in by the caller (``windowcount.datasets.synthetic_frames.texture_images_for``).
"""
from __future__ import annotations

import csv
import dataclasses
import io
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from windowcount.synthetic.facade import OCCLUDER_KINDS, Facade, FacadeConfig, facade_from_image, generate_facade
from windowcount.synthetic.flight_plan import CameraConfig, FlightConfig, FlightPlan, TelemetryNoise, plan_flight, telemetry_row
from windowcount.synthetic.render import FrameRenderer, RenderConfig, frame_annotations
from windowcount.flights.tello_log import write_tello_log
from windowcount.atomic_io import atomic_write_bytes
from windowcount.camera import CameraIntrinsics, image_to_facade
from windowcount.image_io import write_image_atomic

__all__ = [
    "CameraConfig", "CmpSourceConfig", "FacadeConfig", "FlightConfig", "GeneratorConfig", "ImageSourceConfig", "RenderConfig",
    "RenderedFlight", "TelemetryNoise", "IMAGE_SOURCES", "IN_VIEW_MIN", "MATCH_SPLIT", "SOURCES", "STRIP_RULE", "build_facade",
    "config_key_fields", "generate_facade", "generate_flights", "generator_config", "image_source", "make_flight",
    "render_flight", "small_config", "write_flight",
]

# share of a window's image area that must be inside the image of some frame for it to count
IN_VIEW_MIN = 0.5
STRIP_RULE = (
    "a window is within the swept strip when at least half of its area (in_frame_fraction >= 0.5) "
    "lies inside the image of at least one frame; occluded windows count, windows only ever seen "
    "less than half in view do not; storeys = storeys holding at least one such window"
)


IMAGE_SOURCES: tuple[str, ...] = ("cmp", "spb", "labelmefacade")  # photo datasets used as facade textures
SOURCES: tuple[str, ...] = ("procedural", *IMAGE_SOURCES)
# texture split "match": the photos of the flights' own split (train flights over train photos,
# val flights over val photos, ...), so no val/test photo is seen in training
MATCH_SPLIT = "match"

# Field metadata of a GeneratorConfig field added after the cache key was introduced: it is left
# out of config_key_fields while it keeps its default, so the key (and the cached flights) of a
# config written before the field existed stays the same.
ADDED_FIELD = {"cache_key": "omit_default"}


@dataclass
class ImageSourceConfig:
    """Photos of a real facade dataset as facade textures (``facade=cmp|spb|labelmefacade``)."""

    root: str = ""  # the dataset's root (cmp: holds base/); the configs fill it from paths.data_dir
    split: str = "all"  # train | val | test | all | match (the flights' own split)
    window_width_m: float | None = 1.2  # metric scale: median window width ...
    storey_height_m: float | None = None  # ... or, when set, the median window-row spacing
    min_windows: int = 4  # skip images with fewer (labelled, not ignored) windows


CmpSourceConfig = ImageSourceConfig  # the name of the cmp section before other photo sources existed


def _matched_source() -> ImageSourceConfig:
    return ImageSourceConfig(split=MATCH_SPLIT)


@dataclass
class GeneratorConfig:
    facade: FacadeConfig = field(default_factory=FacadeConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    cmp: ImageSourceConfig = field(default_factory=ImageSourceConfig)
    source: str = "procedural"  # procedural | cmp | spb | labelmefacade
    png_compression: int = 1  # 0-9; noisy frames hardly compress, 1 is fastest
    spb: ImageSourceConfig = field(default_factory=_matched_source, metadata=ADDED_FIELD)
    labelmefacade: ImageSourceConfig = field(default_factory=_matched_source, metadata=ADDED_FIELD)


def image_source(cfg: GeneratorConfig) -> ImageSourceConfig:
    """The photo-source section of ``cfg.source`` (``cfg.cmp`` for cmp, ...); ValueError otherwise."""
    if cfg.source not in IMAGE_SOURCES:
        raise ValueError(f"synthetic generator: source {cfg.source!r} has no photos; expected one of {IMAGE_SOURCES}")
    return getattr(cfg, cfg.source)


def _field_default(f: dataclasses.Field):
    return f.default_factory() if f.default is dataclasses.MISSING else f.default  # type: ignore[misc]


def config_key_fields(cfg: typing.Any) -> dict:
    """``dataclasses.asdict(cfg)`` without the :data:`ADDED_FIELD` fields that keep their default:
    what a cache key hashes, unchanged for configs that do not use the added fields."""
    d = dataclasses.asdict(cfg)

    def prune(obj: typing.Any, out: dict) -> None:
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.metadata.get("cache_key") == "omit_default" and v == _field_default(f):
                del out[f.name]
            elif dataclasses.is_dataclass(v):
                prune(v, out[f.name])

    prune(cfg, d)
    return d


def _build(cls, d: typing.Mapping | None, where: str, base: typing.Any = None):
    """A dataclass from a (nested) mapping, over ``base`` (the field's own default, which may
    differ from ``cls()``, e.g. ``spb.split``); unknown keys are an error naming them."""
    if d is None:
        return cls() if base is None else base
    if dataclasses.is_dataclass(d):
        return d
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(d) - set(fields)
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}; expected some of {sorted(fields)}")
    kw = {}
    for k, v in d.items():
        t = hints[k]
        if dataclasses.is_dataclass(t):
            kw[k] = _build(t, v, f"{where}.{k}", _field_default(fields[k]))
        elif isinstance(v, (list, tuple)):
            kw[k] = tuple(v)
        else:
            kw[k] = v
    return cls(**kw) if base is None else dataclasses.replace(base, **kw)


def generator_config(d: typing.Mapping | None = None) -> GeneratorConfig:
    """GeneratorConfig from plain nested dicts (e.g. ``OmegaConf.to_container(cfg)``), with keys
    ``facade`` (or ``procedural``), ``flight``, ``render``, ``cmp``, ``spb``, ``labelmefacade``,
    ``source``, ``png_compression``."""
    d = dict(d or {})
    if "procedural" in d:
        d["facade"] = d.pop("procedural")
    return _build(GeneratorConfig, d, "synthetic generator config")


def small_config(**over) -> GeneratorConfig:
    """A fast config for tests: 240x180 frames (f = 230 px, the Tello's field of view), 2-4
    storeys, coarse texture, at most 12 frames."""
    cfg = GeneratorConfig()
    cfg.facade = dataclasses.replace(cfg.facade, storeys=(2, 4), width_m=(8.0, 14.0), px_per_m=30.0)
    cfg.flight = dataclasses.replace(cfg.flight, camera=CameraConfig(240, 180, 230.0, 230.0), step_m=(0.4, 0.5), max_frames=12)
    for k, v in over.items():
        setattr(cfg, k, v)
    return cfg


@dataclass
class RenderedFlight:
    """A synthetic flight rendered in memory, with its truth (what :func:`write_flight` writes);
    :class:`windowcount.flights.flight.Flight` is a flight read back from disk."""

    flight_id: str
    facade: Facade
    intrinsics: CameraIntrinsics
    plan: FlightPlan
    image_names: list[str]
    frames: list[np.ndarray]  # RGB uint8, empty when rendered with images=False
    annotations: list[list[dict]]
    telemetry: list[dict]
    sequence: dict
    truth: dict
    mount_pitch_deg: float


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def _truth(flight_id: str, facade: Facade, intr: CameraIntrinsics, plan: FlightPlan, names: list[str],
           anns: list[list[dict]], fcfg: FlightConfig) -> dict:
    lay = facade.layout
    n = len(lay.windows_m)
    flat = [a for frame in anns for a in frame]
    ids = np.array([a["window_id"] for a in flat], np.int64)
    # best view over the frames: a window at least half in view counts (a detector finds it; the
    # detection data set keeps the same windows as positives, min_in_frame 0.5)
    in_max, occ_max = np.zeros(n), np.zeros(n)
    np.maximum.at(in_max, ids, np.array([a["in_frame_fraction"] for a in flat], np.float64))
    np.maximum.at(occ_max, ids, np.array([a["occluded_fraction"] for a in flat], np.float64))
    counted = in_max >= IN_VIEW_MIN
    thr = facade.occluded_threshold
    st = lay.window_storey
    storeys = sorted({int(s) for s in st[counted]})
    per_storey = [int(np.sum(counted & (st == s))) for s in storeys]
    areas = (lay.windows_m[:, 2] - lay.windows_m[:, 0]) * (lay.windows_m[:, 3] - lay.windows_m[:, 1])
    # swept strip: bounding box of the frames' footprints on the facade, clipped to the facade
    w, h = intr.width, intr.height
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    foot = np.concatenate([image_to_facade(corners, intr, p) for p in plan.poses])
    foot = foot[np.isfinite(foot).all(axis=1)]
    sx1, sx2 = float(np.clip(foot[:, 0].min(), 0, lay.width_m)), float(np.clip(foot[:, 0].max(), 0, lay.width_m))
    sy1, sy2 = float(np.clip(foot[:, 1].min(), 0, lay.height_m)), float(np.clip(foot[:, 1].max(), 0, lay.height_m))
    strip_area = max((sx2 - sx1) * (sy2 - sy1), 1e-9)
    tops = lay.windows_m[counted, 3]
    return {
        "flight_id": flight_id,
        "facade_id": facade.facade_id,
        "facade_source": lay.source,
        "strip_rule": STRIP_RULE,
        "windows": int(counted.sum()),
        "storeys": len(storeys),
        "windows_per_storey": per_storey,
        "storey_indices": storeys,
        "storey_heights_m": [_r(lay.storey_heights_m[s]) for s in storeys],
        "storey_bottoms_m": [_r(lay.storey_bottoms_m[s]) for s in storeys],
        "top_window_height_m": _r(tops.max()) if len(tops) else None,
        "window_to_facade_ratio": _r(areas.sum() / (lay.width_m * lay.height_m), 6),
        "window_to_facade_ratio_strip": _r(areas[counted].sum() / strip_area, 6),
        "swept_strip_m": {"x1": _r(sx1), "y1": _r(sy1), "x2": _r(sx2), "y2": _r(sy2)},
        "facade_width_m": _r(lay.width_m),
        "facade_height_m": _r(lay.height_m),
        "facade_storeys": int(lay.num_storeys),
        "facade_windows": int(n),
        "facade_windows_per_storey": [int(np.sum(st == s)) for s in range(lay.num_storeys)],
        "facade_storey_heights_m": [_r(x) for x in lay.storey_heights_m],
        "facade_storey_bottoms_m": [_r(x) for x in lay.storey_bottoms_m],
        "irregular_storeys": [int(s) for s in lay.irregular_storeys],
        "window_box_format": "[x_left, y_bottom, x_right, y_top] in facade metres (X right, Y up from the take-off ground)",
        "window_boxes_m": [
            {"id": i, "storey": int(st[i]), "box": [_r(v) for v in lay.windows_m[i]], "counted": bool(counted[i]),
             "in_frame_fraction_max": _r(in_max[i]), "occluded": bool(occ_max[i] > thr),
             "occluded_fraction_max": _r(occ_max[i])}
            for i in range(n)
        ],
        "distractors": [{"kind": e.kind, "box": [_r(v) for v in e.box]} for e in lay.elements
                        if e.kind not in OCCLUDER_KINDS],
        "occluders": [{"kind": e.kind, "box": [_r(v) for v in e.box]} for e in lay.occluders],
        "occluder_depth_m": _r(lay.occluder_depth_m),
        "camera": intr.to_dict(),
        "depth_m_nominal": _r(fcfg.depth_m),
        "depth_m_true_mean": _r(plan.depth_true_m),
        "pitch_offset_deg_nominal": _r(fcfg.mount_pitch_deg),
        "pitch_offset_deg_true": _r(plan.mount_true_deg),
        "attitude_mode": fcfg.attitude_mode,
        "heading_deg": int(plan.heading_deg),
        "poses": [
            {"image": nm, "x_m": _r(p.x), "height_m": _r(p.height), "depth_m": _r(p.depth),
             "pitch_deg": _r(p.pitch_deg), "roll_deg": _r(p.roll_deg), "yaw_deg": _r(p.yaw_deg)}
            for nm, p in zip(names, plan.poses)
        ],
    }


def make_flight(facade: Facade, flight_cfg: FlightConfig, rng: np.random.Generator,
                render_cfg: RenderConfig | None = None, flight_id: str = "flight", images: bool = True,
                ) -> tuple[RenderedFlight, FrameRenderer]:
    """:func:`render_flight` that also returns the renderer (to render frames one at a time)."""
    render_cfg = render_cfg or RenderConfig()
    intr = flight_cfg.camera.intrinsics()
    lay = facade.layout
    plan = plan_flight(lay.height_m, lay.width_m, flight_cfg, rng)
    renderer = FrameRenderer(facade, intr, render_cfg, int(rng.integers(2**63)))
    names = [f"{flight_id}_{k:03d}_{int(s['h']):06d}.png" for k, s in enumerate(plan.states)]
    thr = facade.occluded_threshold
    anns = [frame_annotations(facade, intr, p, thr) for p in plan.poses]
    frames = [renderer.render(p, s) for p, s in zip(plan.poses, plan.frame_seeds)] if images else []
    tele = [telemetry_row(nm, s, flight_cfg.mount_pitch_deg, plan.heading_deg) for nm, s in zip(names, plan.states)]
    sequence = {
        "camera": intr.to_dict(),
        "depth_m": float(flight_cfg.depth_m),
        "pitch_offset_deg": float(flight_cfg.mount_pitch_deg),
        "telemetry": "myfile.txt",
    }
    truth = _truth(flight_id, facade, intr, plan, names, anns, flight_cfg)
    flight = RenderedFlight(flight_id, facade, intr, plan, names, frames, anns, tele, sequence, truth, flight_cfg.mount_pitch_deg)
    return flight, renderer


def render_flight(facade: Facade, flight_cfg: FlightConfig, rng: np.random.Generator,
                  render_cfg: RenderConfig | None = None, flight_id: str = "flight", images: bool = True) -> RenderedFlight:
    """A climb along ``facade``: true poses, Tello log, frames (RGB), annotations and truth."""
    return make_flight(facade, flight_cfg, rng, render_cfg, flight_id, images)[0]


# -- writing -----------------------------------------------------------------------------------


TELEMETRY_COLUMNS = ("image", "time_s", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "tof_cm")


def write_flight(flight: RenderedFlight, out_dir: str | Path, png_compression: int = 1) -> Path:
    """Write a flight folder (every file atomically). Returns the folder."""
    out = Path(out_dir)
    img_dir = out / "images"
    img_dir.mkdir(parents=True, exist_ok=True)
    if len(flight.frames) != len(flight.image_names):
        raise ValueError(f"flight {flight.flight_id}: {len(flight.frames)} frames for {len(flight.image_names)} "
                         "names (render it with images=True before writing)")
    # frames of an earlier run into the same folder that this flight does not have (a re-run
    # with other settings) would be read as part of it: remove them
    keep = set(flight.image_names)
    for old in img_dir.glob(f"{flight.flight_id}_*.png"):
        if old.name not in keep:
            old.unlink()
    for name, img in zip(flight.image_names, flight.frames):
        write_image_atomic(img_dir / name, img, order="rgb", png_compression=int(png_compression))
    write_tello_log(img_dir / "myfile.txt", list(zip(flight.image_names, flight.plan.states)))
    s = io.StringIO()
    wr = csv.DictWriter(s, fieldnames=TELEMETRY_COLUMNS, lineterminator="\n")
    wr.writeheader()
    wr.writerows(flight.telemetry)
    atomic_write_bytes(out / "telemetry.csv", s.getvalue().encode("utf-8"))
    atomic_write_bytes(out / "sequence.yaml", yaml.safe_dump(flight.sequence, sort_keys=False).encode("utf-8"))
    anns = {
        "flight_id": flight.flight_id,
        "facade_id": flight.facade.facade_id,
        "image_size": [flight.intrinsics.width, flight.intrinsics.height],
        "corner_order": ["top_left", "top_right", "bottom_right", "bottom_left"],
        # only written when false, so flights over complete-label facades keep their bytes
        **({} if flight.facade.complete_labels else {"complete_labels": False}),
        "frames": [{"image": nm, "windows": a} for nm, a in zip(flight.image_names, flight.annotations)],
    }
    atomic_write_bytes(out / "annotations.json", json.dumps(anns, indent=1).encode("utf-8"))
    atomic_write_bytes(out / "truth.json", json.dumps(flight.truth, indent=1).encode("utf-8"))
    return out


# -- many flights ------------------------------------------------------------------------------


def flight_rngs(seed_words: typing.Sequence[int]) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent streams (facade layout, facade painting, flight) of one flight."""
    ss = np.random.SeedSequence([int(w) for w in seed_words])
    return tuple(np.random.default_rng(c) for c in ss.spawn(3))  # type: ignore[return-value]


_SOURCE_NAMES = {"cmp": "CMP", "spb": "SPB", "labelmefacade": "LabelMeFacade"}


def build_facade(cfg: GeneratorConfig, seed_words: typing.Sequence[int], facade_id: str,
                 cmp_images: typing.Any = None) -> tuple[Facade, np.random.Generator]:
    """The facade of one flight (procedural or a photo) and the flight's random stream.
    ``cmp_images`` (``facade=cmp|spb|labelmefacade``): the photo dataset the facades are drawn
    from (``len``, ``annotations(k)``, ``[k]``), e.g. ``windowcount.datasets.cmp.CmpFacade(root,
    split)``; given by the caller so the renderer does not depend on the dataset readers. Its
    samples' ``complete_labels`` is carried by the facade (and the written flight)."""
    r_layout, r_paint, r_flight = flight_rngs(seed_words)
    if cfg.source == "procedural":
        from windowcount.synthetic.facade import generate_layout, paint_facade

        return paint_facade(generate_layout(r_layout, cfg.facade), r_paint, cfg.facade, facade_id), r_flight
    if cfg.source in IMAGE_SOURCES:
        from windowcount.structures import quads_to_boxes

        src = image_source(cfg)
        name = _SOURCE_NAMES[cfg.source]
        if cmp_images is None:
            raise ValueError(f"facade={cfg.source}: give the {name} dataset (cmp_images=the dataset of "
                             f"{cfg.source} photos, e.g. windowcount.datasets.synthetic_frames.texture_images_for(cfg))")
        ds = cmp_images
        n = len(ds)
        if n == 0:
            raise ValueError(f"facade={cfg.source}: no images in {src.root} (split {src.split})")
        if cfg.source == "cmp":
            # the draw of the first release, kept so cmp flights (and their cache) stay the same
            for _ in range(50):  # draw an image with enough windows
                k = int(r_layout.integers(n))
                ann = ds.annotations(k)
                if len(ann) >= src.min_windows:
                    break
            sample = ds[k]
            quads = sample.quads
        else:
            # street photos: many have few boxed windows; draw among those with enough
            counts = np.array([int(np.count_nonzero(~ds.annotations(j).ignore)) for j in range(n)])
            ok = np.flatnonzero(counts >= src.min_windows)
            if len(ok) == 0:
                raise ValueError(f"facade={cfg.source}: none of the {n} images in {src.root} (split {src.split}) has "
                                 f"{src.min_windows} or more labelled windows (set {cfg.source}.min_windows lower)")
            sample = ds[int(ok[r_layout.integers(len(ok))])]
            quads = sample.quads[~sample.ignore]  # an ignored region is not a window of the facade
        fid = f"{cfg.source}:{Path(sample.path).stem}"
        fac = facade_from_image(sample.image, quads_to_boxes(quads), r_paint, cfg.facade, src.window_width_m,
                                src.storey_height_m, fid, source=cfg.source,
                                complete_labels=bool(getattr(sample, "complete_labels", True)))
        return fac, r_flight
    raise ValueError(f"facade must be one of {'|'.join(SOURCES)}, got {cfg.source!r}")


def generate_flights(cfg: GeneratorConfig, out_dir: str | Path, sequences: int, seed: int, progress: bool = False,
                     stream: int | None = None, cmp_images: typing.Any = None) -> list[Path]:
    """Write ``sequences`` flights ``out_dir/flight_NNNN``; flight i is seeded by ``(seed, i)``,
    or ``(seed, stream, i)`` when a stream is given (the dataset's splits use their own)."""
    if cfg.source not in SOURCES:
        raise ValueError(f"facade must be one of {'|'.join(SOURCES)}, got {cfg.source!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(int(sequences)):
        fid = f"flight_{i:04d}"
        words = (seed, i) if stream is None else (seed, stream, i)
        facade, rng = build_facade(cfg, words, fid if cfg.source == "procedural" else "", cmp_images)
        flight = render_flight(facade, cfg.flight, rng, cfg.render, flight_id=fid)
        paths.append(write_flight(flight, out / fid, cfg.png_compression))
        if progress:
            t = flight.truth
            print(f"{out / fid}: {len(flight.frames)} frames, {t['windows']} windows, {t['storeys']} storeys "
                  f"({facade.facade_id})", flush=True)
    return paths
