"""Synthetic UAV flights: geometry, annotation/pixel agreement, truth, telemetry, determinism."""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from windowcount.config import CONFIG_DIR, PROJECT_ROOT
from windowcount.synthetic.generator import (
    GeneratorConfig,
    build_facade,
    generate_flights,
    generator_config,
    make_flight,
    render_flight,
    small_config,
    write_flight,
)
from windowcount.synthetic.facade import generate_layout
from windowcount.synthetic.flight_plan import plan_flight
from windowcount.synthetic.render import RenderConfig
from windowcount.flights.tello_log import read_tello_log
from windowcount.camera import facade_to_image_homography, image_to_facade, project_points

MAGENTA = (255, 0, 255)


def _window_pixels(img: np.ndarray, wall: list[int]) -> np.ndarray:
    """Pixels more than half window: at an edge the bilinear warp blends the magenta window
    with the wall, and a pixel is > 50% window when its centre is inside the edge."""
    r, g = img[..., 0].astype(int), img[..., 1].astype(int)
    return (g < wall[1] / 2.0) & (r - g > 60)


def _inside(quad: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Pixels whose centre (integer coordinates) lies inside a convex quad in CORNER_ORDER."""
    ys, xs = np.mgrid[: shape[0], : shape[1]]
    inside = np.ones(shape, bool)
    for k in range(4):
        (x0, y0), (x1, y1) = quad[k], quad[(k + 1) % 4]
        inside &= (x1 - x0) * (ys - y0) - (y1 - y0) * (xs - x0) >= 0  # right of each edge (y down)
    return inside


def _test_cfg(**facade_over) -> GeneratorConfig:
    """Small frames, flat facade with magenta windows, no photometric degradation."""
    cfg = small_config()
    cfg.facade = dataclasses.replace(cfg.facade, test_colour=MAGENTA, tree_prob=0.0, pole_prob=0.0, **facade_over)
    cfg.render = RenderConfig(degrade=False)
    return cfg


def _flight(cfg: GeneratorConfig, seed: int, images: bool = True):
    facade, rng = build_facade(cfg, (seed, 0), f"t{seed}")
    return make_flight(facade, cfg.flight, rng, cfg.render, flight_id=f"t{seed}", images=images)


def test_projection_round_trip_through_renderer_mapping():
    cfg = _test_cfg()
    flight, renderer = _flight(cfg, 1, images=False)
    fac, intr = flight.facade, flight.intrinsics
    rng = np.random.default_rng(0)
    for pose in flight.plan.poses[::3]:
        # facade points the camera sees: back-project random pixels, then project again
        px = rng.uniform([0, 0], [intr.width - 1, intr.height - 1], (50, 2))
        pts = image_to_facade(px, intr, pose)
        uv, z = project_points(np.column_stack([pts, np.zeros(len(pts))]), intr, pose)
        assert np.all(z > 0)
        assert np.abs(uv - px).max() < 1e-6
        # the renderer's texture -> image map sends a facade point's texel to its pixel
        m = facade_to_image_homography(intr, pose) @ np.linalg.inv(fac.texture_from_facade)
        tex = np.column_stack([pts, np.ones(len(pts))]) @ fac.texture_from_facade.T
        img = tex @ m.T
        assert np.abs(img[:, :2] / img[:, 2:] - px).max() < 1e-6


def test_rendered_point_lands_on_its_projection():
    """A bright texel blob rendered by the warp sits where the pinhole model projects its
    facade point (sub-pixel), so the half-pixel conventions of texture, warp and camera agree."""
    cfg = _test_cfg()
    flight, renderer = _flight(cfg, 2, images=False)
    fac, intr = flight.facade, flight.intrinsics
    pose = flight.plan.poses[len(flight.plan.poses) // 2]
    fac.texture[:] = 0
    fac.ground_texture[:] = 0
    target = image_to_facade(np.array([[101.3, 77.8]]), intr, pose)[0]
    c, r, _ = fac.texture_from_facade @ [target[0], target[1], 1.0]
    ci, ri = int(round(c)), int(round(r))
    fac.texture[ri - 2:ri + 3, ci - 2:ci + 3] = 255
    centre = np.linalg.inv(fac.texture_from_facade) @ [ci, ri, 1.0]  # the blob's facade centre
    img = renderer.render_geometry(pose)[..., 0].astype(np.float64)
    ys, xs = np.mgrid[: img.shape[0], : img.shape[1]]
    found = np.array([(img * xs).sum(), (img * ys).sum()]) / img.sum()
    expect, _ = project_points(np.array([[centre[0], centre[1], 0.0]]), intr, pose)
    assert np.abs(found - expect[0]).max() < 0.25


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_every_annotated_quad_matches_the_rendered_window(seed):
    cfg = _test_cfg()
    flight, _ = _flight(cfg, seed)
    intr = flight.intrinsics
    checked = 0
    for img, anns in zip(flight.frames, flight.annotations):
        is_win = _window_pixels(img, flight.facade.layout.style["wall"])
        mask = np.zeros(img.shape[:2], bool)
        for a in anns:
            one = _inside(np.array(a["quad"]), img.shape[:2])
            inner = cv2.erode(one.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=1) > 0
            if inner.sum() > 20:  # the pixels well inside each annotated window are window
                assert is_win[inner].mean() > 0.995, (a, seed)
                checked += 1
            mask |= one
        outer = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert not is_win[~outer].any()  # and no window pixel lies outside every quad
        if mask.sum() > 200:  # pixel-centre rasterisation of the quads = the rendered windows
            assert (is_win & mask).sum() / (is_win | mask).sum() > 0.98, seed
        # flags agree with the geometry
        for a in anns:
            q = np.array(a["quad"])
            inside = np.all((q >= -0.5) & (q <= [intr.width - 0.5, intr.height - 0.5]))
            assert a["truncated"] == (not inside)
    assert checked > 5


def test_occluded_flag_matches_hidden_window_pixels():
    cfg = _test_cfg()
    cfg.facade = dataclasses.replace(cfg.facade, tree_prob=1.0, pole_prob=1.0)
    seen = 0
    for seed in range(6):
        flight, _ = _flight(cfg, 10 + seed)
        for img, anns in zip(flight.frames, flight.annotations):
            is_win = _window_pixels(img, flight.facade.layout.style["wall"])
            for a in anns:
                if a["truncated"]:
                    continue
                one = _inside(np.array(a["quad"]), img.shape[:2])
                if one.sum() < 100:
                    continue
                hidden = 1.0 - is_win[one].mean()
                assert abs(hidden - a["occluded_fraction"]) < 0.12, (seed, a)
                assert a["occluded"] == (a["occluded_fraction"] > cfg.facade.occluded_threshold)
                seen += a["occluded"]
    assert seen > 0


def test_truth_counts_agree_with_facade_description():
    cfg = _test_cfg(width_m=(4.5, 5.0), window_gap_m=(0.8, 1.0), window_width_m=(0.9, 1.0))
    # the whole climb, centred, little yaw drift: the view (7.8 m wide at 7.5 m) covers the width
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=0, lateral_start=(0.5, 0.5), yaw_drift_deg=(1.0, 2.0))
    for seed in range(4):
        flight, _ = _flight(cfg, 20 + seed, images=False)
        lay, t = flight.facade.layout, flight.truth
        per_storey = np.bincount(lay.window_storey, minlength=lay.num_storeys).tolist()
        assert t["facade_windows_per_storey"] == per_storey
        assert t["facade_windows"] == len(lay.windows_m) == sum(per_storey)
        assert t["facade_storeys"] == lay.num_storeys
        # a narrow facade seen over the whole climb: every window is in the swept strip
        assert t["windows"] == t["facade_windows"]
        assert t["storeys"] == lay.num_storeys
        assert t["windows_per_storey"] == per_storey
        assert np.allclose(t["storey_heights_m"], lay.storey_heights_m, atol=1e-4)
        assert t["facade_height_m"] == pytest.approx(lay.height_m, abs=1e-4)
        area = np.prod(lay.windows_m[:, 2:] - lay.windows_m[:, :2], axis=1).sum()
        assert t["window_to_facade_ratio"] == pytest.approx(area / (lay.width_m * lay.height_m), rel=1e-3)
        assert len(t["poses"]) == len(flight.image_names)


def _in_view_fraction(quads: np.ndarray, w: int, h: int, grid: int = 48) -> np.ndarray:
    """(N,) share of each convex image quad (N, 4, 2) inside [-0.5, W-0.5] x [-0.5, H-0.5], by
    sampling a grid over the quad's bounding box (independent of the annotation's polygon clip)."""
    lo, hi = quads.min(1), quads.max(1)
    t = (np.arange(grid) + 0.5) / grid
    xs = lo[:, None, None, 0] + t[None, None, :] * (hi - lo)[:, None, None, 0]  # (N, 1, G)
    ys = lo[:, None, None, 1] + t[None, :, None] * (hi - lo)[:, None, None, 1]  # (N, G, 1)
    in_quad = np.ones((len(quads), grid, grid), bool)
    for k in range(4):
        a, b = quads[:, k], quads[:, (k + 1) % 4]
        in_quad &= ((b[:, 0] - a[:, 0])[:, None, None] * (ys - a[:, None, None, 1])
                    - (b[:, 1] - a[:, 1])[:, None, None] * (xs - a[:, None, None, 0])) >= 0
    in_img = (xs >= -0.5) & (xs <= w - 0.5) & (ys >= -0.5) & (ys <= h - 0.5)
    return (in_quad & in_img).sum((1, 2)) / np.maximum(in_quad.sum((1, 2)), 1)


def test_strip_rule_recomputed_independently():
    """On wide facades, counted windows = windows at least half inside some frame (recomputed
    with project_points and grid sampling, not the annotation code); some of them are never
    seen whole (the rule is not the old all-four-corners one)."""
    cfg = _test_cfg(width_m=(18.0, 24.0))
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=0)
    flight, _ = _flight(cfg, 30, images=False)
    lay, intr = flight.facade.layout, flight.intrinsics
    b = lay.windows_m
    corners = np.stack([b[:, [0, 3]], b[:, [2, 3]], b[:, [2, 1]], b[:, [0, 1]]], axis=1).reshape(-1, 2)
    pts = np.column_stack([corners, np.zeros(len(corners))])
    best = np.zeros(len(b))
    whole = np.zeros(len(b), bool)
    for pose in flight.plan.poses:
        uv, z = project_points(pts, intr, pose)
        q = uv.reshape(-1, 4, 2)
        ahead = (z.reshape(-1, 4) > 1e-3).all(1)
        frac = np.where(ahead, _in_view_fraction(np.where(ahead[:, None, None], q, 0.0), intr.width, intr.height), 0)
        best = np.maximum(best, frac)
        whole |= ahead & np.all((q >= -0.5) & (q <= [intr.width - 0.5, intr.height - 0.5]), axis=(1, 2))
    truth = np.array([w["counted"] for w in flight.truth["window_boxes_m"]])
    clear = np.abs(best - 0.5) > 0.03  # the grid estimate is a few per cent off at most
    assert clear.mean() > 0.9
    assert np.array_equal(truth[clear], best[clear] >= 0.5)
    recorded = np.array([w["in_frame_fraction_max"] for w in flight.truth["window_boxes_m"]])
    assert np.abs(recorded - best).max() < 0.03
    assert 0 < truth.sum() < len(b)  # a wide facade is only partly swept
    assert (truth & ~whole).any() and not (whole & ~truth).any()  # half-seen windows now count
    assert flight.truth["windows"] == truth.sum()
    assert flight.truth["storeys"] == len(set(lay.window_storey[truth].tolist()))


def test_distractors_do_not_overlap_windows():
    cfg = GeneratorConfig()
    kinds = set()
    for seed in range(40):
        lay = generate_layout(np.random.default_rng(seed), cfg.facade)
        w = lay.windows_m
        assert np.all(w[:, 2] > w[:, 0]) and np.all(w[:, 3] > w[:, 1])
        assert np.all(w[:, 0] >= 0) and np.all(w[:, 2] <= lay.width_m) and np.all(w[:, 3] <= lay.height_m)
        for e in lay.elements:
            kinds.add(e.kind)
            if e.kind in ("tree", "pole"):  # in front of the facade: may hide windows (occluded flag)
                continue
            x1, y1, x2, y2 = e.box
            hit = (x1 < w[:, 2]) & (x2 > w[:, 0]) & (y1 < w[:, 3]) & (y2 > w[:, 1])
            assert not hit.any(), (seed, e)
        assert 2 <= lay.num_storeys <= 15
        assert np.all((lay.storey_heights_m > 2.6) & (lay.storey_heights_m < 4.7))
    assert {"door", "balcony", "ac_unit", "pipe", "signboard", "panel", "tree", "pole"} <= kinds


def test_written_flight_log_parses_and_telemetry_agrees(tmp_path):
    cfg = small_config()
    facade, rng = build_facade(cfg, (7, 0), "w7")
    flight = render_flight(facade, cfg.flight, rng, cfg.render, flight_id="w7")
    out = write_flight(flight, tmp_path / "w7")
    frames = read_tello_log(out / "images" / "myfile.txt")
    assert [f.image for f in frames] == flight.image_names
    for f in frames:
        assert (out / "images" / f.image).is_file()
        assert int(re.search(r"_(\d+)\.png$", f.image).group(1)) == f.state["h"]  # <name>_<h_cm>.png
        assert all(float(f.state[k]).is_integer() for k in ("pitch", "roll", "yaw", "h", "tof", "bat", "time"))
        assert {"baro", "agx", "agy", "agz", "bat", "time", "tof", "h"} <= set(f.state)
    text = (out / "images" / "myfile.txt").read_text()
    assert re.match(r"ImgName: \S+\.png , \{'pitch': -?\d+, 'roll': -?\d+, 'yaw': -?\d+, ", text)
    seq = yaml.safe_load((out / "sequence.yaml").read_text())
    assert set(seq) == {"camera", "depth_m", "pitch_offset_deg", "telemetry"}
    assert set(seq["camera"]) == {"width", "height", "fx", "fy", "cx", "cy"} and seq["telemetry"] == "myfile.txt"
    with open(out / "telemetry.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["image", "time_s", "height_m", "pitch_deg", "roll_deg", "yaw_deg", "tof_cm"]
    assert len(rows) == len(frames)
    truth = json.loads((out / "truth.json").read_text())
    for row, f, pose in zip(rows, frames, truth["poses"]):
        assert row["image"] == f.image == pose["image"]
        assert float(row["height_m"]) == pytest.approx(f.state["h"] / 100)
        assert float(row["pitch_deg"]) == pytest.approx(f.state["pitch"] + seq["pitch_offset_deg"])
        assert float(row["roll_deg"]) == pytest.approx(f.state["roll"])
        assert int(row["tof_cm"]) == f.state["tof"] and int(row["time_s"]) == f.state["time"]
        assert abs(f.state["h"] / 100 - pose["height_m"]) < 0.2  # noisy log near the true height
    heights = np.array([p["height_m"] for p in truth["poses"]])
    assert heights[0] < 1.3 and np.all(np.diff(heights) >= 0.2 - 1e-9)
    anns = json.loads((out / "annotations.json").read_text())
    assert [fr["image"] for fr in anns["frames"]] == flight.image_names
    img = cv2.imread(str(out / "images" / flight.image_names[0]))
    assert img.shape == (cfg.flight.camera.height, cfg.flight.camera.width, 3)


def test_tof_out_of_range_and_climb_to_roof():
    cfg = GeneratorConfig()
    lay = generate_layout(np.random.default_rng(0), dataclasses.replace(cfg.facade, storeys=(5, 5)))
    plan = plan_flight(lay.height_m, lay.width_m, cfg.flight, np.random.default_rng(1))
    h = np.array([p.height for p in plan.poses])
    tof = np.array([s["tof"] for s in plan.states])
    assert np.all(tof[h > 8.0] == 6553) and np.all(tof[h < 6.5] < 800)
    assert h[-1] >= lay.height_m - 0.3 and h[0] <= 1.2
    steps = np.diff(h)
    assert steps.min() >= 0.2 and steps.max() <= 0.5


def _hash_tree(root) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(tmp_path):
    cfg = small_config()
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=4)
    generate_flights(cfg, tmp_path / "a", 2, seed=11)
    generate_flights(cfg, tmp_path / "b", 2, seed=11)
    generate_flights(cfg, tmp_path / "c", 2, seed=11)
    generate_flights(cfg, tmp_path / "c", 2, seed=12)  # a re-run with another seed over the folders
    ha, hb, hc = _hash_tree(tmp_path / "a"), _hash_tree(tmp_path / "b"), _hash_tree(tmp_path / "c")
    assert len(hc) == len(ha)  # no stale frames left behind
    assert ha == hb and len(ha) == 2 * (4 + 5)
    assert ha["flight_0000/truth.json"] != hc["flight_0000/truth.json"]
    assert not list((tmp_path / "a").rglob("*.tmp"))


def test_tello_attitude_mode_statistics():
    """Real-Tello mode: the logged pitch is whole-degree 0..4 noise unrelated to the camera's
    true pitch (fixed mount angle + small jitter); logged yaw constant while the true yaw drifts.
    Gimbal mode: the logged pitch follows the camera."""
    cfg = GeneratorConfig()
    true_p, log_p, drifts = [], [], []
    for seed in range(12):
        plan = plan_flight(20.0, 15.0, cfg.flight, np.random.default_rng(seed))
        p = np.array([q.pitch_deg for q in plan.poses])
        lp = np.array([s["pitch"] for s in plan.states])
        yaw_log = np.array([s["yaw"] for s in plan.states])
        yaw = np.array([q.yaw_deg for q in plan.poses])
        assert np.all(np.isin(lp, [0, 1, 2, 3, 4]))
        assert np.all(yaw_log == yaw_log[0])
        drifts.append(np.abs(yaw).max())
        assert np.abs(yaw).max() < 9.5
        true_p.append(p)
        log_p.append(lp)
    tp, lp = np.concatenate(true_p), np.concatenate(log_p)
    assert abs(tp.mean() - cfg.flight.mount_pitch_deg) < 0.1 and tp.std() < 0.5
    assert abs(np.corrcoef(tp, lp)[0, 1]) < 0.15
    assert len(set(lp.tolist())) >= 4
    assert max(drifts) > 3.0
    g = dataclasses.replace(cfg.flight, attitude_mode="gimbal")
    plan = plan_flight(20.0, 15.0, g, np.random.default_rng(0))
    cam = np.array([q.pitch_deg for q in plan.poses])
    logged_cam = np.array([s["pitch"] for s in plan.states]) + g.mount_pitch_deg
    assert np.corrcoef(cam, logged_cam)[0, 1] > 0.9 and np.abs(cam - logged_cam).max() < 1.6


def test_hydra_config_matches_generator_defaults():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        c = compose(config_name="synthetic")
    d = OmegaConf.to_container(c, resolve=True)
    gen = generator_config({"facade": d["procedural"], "flight": d["flight"], "render": d["render"], "cmp": d["cmp"]})
    ref = GeneratorConfig()
    assert gen.facade == ref.facade and gen.flight == ref.flight and gen.render == ref.render
    with pytest.raises(ValueError, match="unknown keys"):
        generator_config({"flight": {"depht_m": 7}})


def test_cli_writes_flights(tmp_path):
    cmd = [sys.executable, "-m", "windowcount", "synthesize", f"out={tmp_path}", "sequences=1", "seed=5",
           "flight.camera.width=160", "flight.camera.height=120", "flight.camera.fx=153", "flight.camera.fy=153",
           "flight.max_frames=3", "procedural.px_per_m=20", "procedural.storeys=[2,3]"]
    r = subprocess.run(cmd, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    f = tmp_path / "flight_0000"
    assert {"images", "telemetry.csv", "sequence.yaml", "annotations.json", "truth.json"} <= {p.name for p in f.iterdir()}
    assert len(list((f / "images").glob("*.png"))) == 3
    assert yaml.safe_load((f / "sequence.yaml").read_text())["camera"]["width"] == 160


def test_cmp_facade_flight(shared_data):
    cfg = small_config(source="cmp")
    cfg.cmp = dataclasses.replace(cfg.cmp, root=str(shared_data / "cmp_facade"), split="val")
    cfg.render = RenderConfig(degrade=False)
    from windowcount.datasets.synthetic_frames import texture_images_for

    with pytest.raises(ValueError, match="give the CMP dataset"):
        build_facade(cfg, (0, 0), "")
    facade, rng = build_facade(cfg, (0, 0), "", texture_images_for(cfg))
    assert facade.facade_id.startswith("cmp:") and len(facade.windows_m) >= cfg.cmp.min_windows
    w = facade.windows_m
    assert np.median(w[:, 2] - w[:, 0]) == pytest.approx(1.2, rel=1e-6)  # the metric scale
    flight = render_flight(facade, cfg.flight, rng, cfg.render, flight_id="c0")
    assert flight.truth["facade_source"] == "cmp" and flight.truth["facade_windows"] == len(w)
    assert any(len(a) for a in flight.annotations)


def test_ground_below_the_base_and_sky_above_the_roof():
    cfg = _test_cfg()
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=0)
    flight, renderer = _flight(cfg, 40, images=False)
    fac, intr, lay = flight.facade, flight.intrinsics, flight.facade.layout
    ground = fac.ground_texture[0, 0].astype(int)
    wall = np.array(lay.style["wall"])
    ys, xs = np.mgrid[: intr.height, : intr.width]
    seen = []
    for pose in (flight.plan.poses[0], flight.plan.poses[-1]):  # ~1 m and the roof
        img = renderer.render_geometry(pose).astype(int)
        h_inv = np.linalg.inv(facade_to_image_homography(intr, pose))
        p = np.stack([xs, ys, np.ones_like(xs)], -1) @ h_inv.T
        x_f, y_f = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        on_facade = (x_f > 0.05) & (x_f < lay.width_m - 0.05)
        below = y_f < -0.05  # the ray meets the ground before the facade plane
        above = on_facade & (y_f > lay.height_m + 0.05)
        wall_px = on_facade & (y_f > 0.05) & (y_f < lay.height_m - 0.05)
        if below.any():
            assert np.abs(img[below] - ground).max() <= 1
        if above.any():
            assert np.abs(img[above] - wall).sum(axis=1).min() > 30  # sky, not wall
        assert (np.abs(img[wall_px] - wall).sum(axis=1) == 0).mean() > 0.6  # wall (the rest: windows)
        seen.append((below.mean(), above.mean()))
    assert seen[0][0] > 0.2 and seen[1][1] > 0.02  # the low frame sees ground, the top one sky


def test_tall_facade_annotations_stay_in_front_of_the_camera():
    """From 1 m the top storeys of a 15-storey facade lie almost 90 deg above the (down-tilted)
    optical axis, some corners behind the image plane: such windows are not in view."""
    cfg = _test_cfg(storeys=(15, 15))
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=3)
    flight, _ = _flight(cfg, 50, images=False)
    w, h = flight.intrinsics.width, flight.intrinsics.height
    assert flight.facade.layout.num_storeys == 15
    for anns in flight.annotations:
        assert anns and all(a["storey"] <= 3 for a in anns)
        for a in anns:
            q = np.array(a["quad"])
            assert np.all(np.abs(q) < 3 * max(w, h)), a
            assert np.all(q[1, 0] > q[0, 0]) and q[3, 1] > q[0, 1]  # corner order survives


# -- real photos as facades (spb, labelmefacade) ---------------------------------------------------

PHOTO_WALL = (180, 180, 180)


def _photo_boxes(n: int) -> np.ndarray:
    """(n, 4) x1, y1, x2, y2 pixel boxes of a 200x160 photo: 12x18 px windows, 4 per row."""
    k = np.arange(n)
    x1, y1 = 20 + 45 * (k % 4), 20 + 45 * (k // 4)
    return np.column_stack([x1, y1, x1 + 12, y1 + 18]).astype(np.float64)


def write_texture_photos(root, fmt: str, counts: list[int], ext: str = ".png") -> dict[str, np.ndarray]:
    """Facade photos with magenta windows on a grey wall, all labelled, in the layout of spb
    (``fmt="yolo"``: images/train + labels/train), labelmefacade (``"coco"``: images/ +
    annotations_train.json / annotations_test.json, each image with one extra crowd box on bare
    wall) or cmp (``"cmp"``: base/*.jpg + .xml). Photo k has ``counts[k]`` windows; returns
    stem -> its window boxes."""
    from tests.helpers.dataset_writers import cmp_object, write_cmp_xml, write_json

    w, h = 200, 160
    out, docs = {}, [{"images": [], "annotations": [], "categories": [{"id": 1, "name": "window"}]} for _ in range(2)]
    for k, n in enumerate(counts):
        stem = f"photo_{k:02d}"
        boxes = _photo_boxes(n)
        img = np.empty((h, w, 3), np.uint8)
        img[:] = PHOTO_WALL
        for x1, y1, x2, y2 in boxes.astype(int):
            img[y1:y2, x1:x2] = MAGENTA
        folder = {"yolo": root / "images" / "train", "coco": root / "images", "cmp": root / "base"}[fmt]
        folder.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(folder / f"{stem}{ext}"), img[..., ::-1])
        if fmt == "yolo":
            lab = root / "labels" / "train" / f"{stem}.txt"
            lab.parent.mkdir(parents=True, exist_ok=True)
            c = (boxes[:, :2] + boxes[:, 2:]) / 2
            lab.write_text("5 0.5 0.9 0.1 0.1\n" + "".join(
                f"0 {cx / w} {cy / h} {(b[2] - b[0]) / w} {(b[3] - b[1]) / h}\n" for (cx, cy), b in zip(c, boxes)))
        elif fmt == "coco":
            doc = docs[k % 2]
            iid = len(doc["images"]) + 1
            doc["images"].append({"id": iid, "file_name": f"images/{stem}{ext}", "width": w, "height": h})
            for b in [*boxes, (180, 140, 195, 155)]:
                x1, y1, x2, y2 = (float(v) for v in b)
                doc["annotations"].append({"id": len(doc["annotations"]) + 1, "image_id": iid, "category_id": 1,
                                           "bbox": [x1, y1, x2 - x1, y2 - y1], "iscrowd": int(x1 == 180),
                                           "segmentation": [[x1, y1, x2, y1, x2, y2, x1, y2]]})
        else:
            write_cmp_xml(root / "base" / f"{stem}.xml",
                          [cmp_object((b[1] / h, b[3] / h), (b[0] / w, b[2] / w)) for b in boxes])
        out[stem] = boxes
    if fmt == "coco":
        write_json(root / "annotations_train.json", docs[0])
        write_json(root / "annotations_test.json", docs[1])
    return out


def _photo_dataset(source: str, root):
    from windowcount.datasets.coco import CocoDataset
    from windowcount.datasets.yolo import YoloDataset

    if source == "spb":
        return YoloDataset(root, split="all", window_class=0, source="spb", complete_labels=False)
    return CocoDataset(root, split="all", ann_file=["annotations_train.json", "annotations_test.json"],
                       source="labelmefacade", complete_labels=False)


@pytest.mark.parametrize("source,fmt", [("spb", "yolo"), ("labelmefacade", "coco")])
def test_photo_texture_flight_windows_come_from_its_boxes(tmp_path, source, fmt):
    boxes = write_texture_photos(tmp_path, fmt, [2, 12, 3])  # only photo_01 has >= min_windows (4)
    ds = _photo_dataset(source, tmp_path)
    cfg = _test_cfg()
    cfg.source = source
    setattr(cfg, source, dataclasses.replace(getattr(cfg, source), root=str(tmp_path)))
    for seed in (0, 1, 2):
        facade, rng = build_facade(cfg, (seed, 0), "", ds)
        assert facade.facade_id == f"{source}:photo_01"  # the photos with 2 and 3 windows are skipped
    assert not facade.complete_labels and facade.layout.source == source
    # the facade's windows are the photo's boxes (the crowd box is not one), scaled by the median width
    ppm = facade.px_per_m
    assert 12 / ppm == pytest.approx(1.2)
    lay = facade.layout
    px = np.column_stack([lay.windows_m[:, 0], lay.height_m - lay.windows_m[:, 3],
                          lay.windows_m[:, 2], lay.height_m - lay.windows_m[:, 1]]) * ppm
    np.testing.assert_allclose(px[np.lexsort(px.T[::-1])], boxes["photo_01"][np.lexsort(boxes["photo_01"].T[::-1])],
                               atol=1e-6)
    # and the frames show them where the annotations say (the annotated quads are the magenta pixels)
    flight = render_flight(facade, cfg.flight, rng, cfg.render, flight_id="p0")
    checked = 0
    for img, anns in zip(flight.frames, flight.annotations):
        is_win = _window_pixels(img, list(PHOTO_WALL))
        mask = np.zeros(img.shape[:2], bool)
        for a in anns:
            assert 0 <= a["window_id"] < 12
            mask |= _inside(np.array(a["quad"]), img.shape[:2])
        if mask.sum() > 200:
            assert (is_win & mask).sum() / (is_win | mask).sum() > 0.95
            checked += 1
    assert checked >= 3
    assert flight.truth["facade_source"] == source and flight.truth["facade_windows"] == 12
    out = write_flight(flight, tmp_path / "out" / "p0")
    assert json.loads((out / "annotations.json").read_text())["complete_labels"] is False


def test_complete_label_flights_keep_their_annotation_bytes(tmp_path):
    """Procedural (and cmp) flights write no complete_labels key: their files stay as before."""
    cfg = small_config()
    cfg.flight = dataclasses.replace(cfg.flight, max_frames=2)
    facade, rng = build_facade(cfg, (0, 0), "f")
    assert facade.complete_labels
    out = write_flight(render_flight(facade, cfg.flight, rng, cfg.render, flight_id="f"), tmp_path / "f")
    assert "complete_labels" not in json.loads((out / "annotations.json").read_text())


def test_photo_source_errors(tmp_path):
    write_texture_photos(tmp_path, "yolo", [2, 3])
    cfg = small_config(source="spb")
    with pytest.raises(ValueError, match="facade=spb: give the SPB dataset"):
        build_facade(cfg, (0, 0), "")
    with pytest.raises(ValueError, match=r"none of the 2 images .* has 4 or more labelled windows"):
        build_facade(cfg, (0, 0), "", _photo_dataset("spb", tmp_path))
    with pytest.raises(ValueError, match=r"facade must be one of procedural\|cmp\|spb\|labelmefacade"):
        generate_flights(small_config(source="zju"), tmp_path / "o", 1, 0)
    assert generator_config({"source": "labelmefacade", "labelmefacade": {"root": "x"}}).labelmefacade.split == "match"


def test_config_key_fields_leave_out_added_fields_at_their_default():
    from windowcount.synthetic.generator import config_key_fields

    cfg = GeneratorConfig()
    old = dataclasses.asdict(cfg)
    for name in ("spb", "labelmefacade"):  # the fields added with the photo sources
        del old[name]
    assert config_key_fields(cfg) == old
    cfg.spb = dataclasses.replace(cfg.spb, root="/data/spb")
    assert config_key_fields(cfg)["spb"]["root"] == "/data/spb" and "labelmefacade" not in config_key_fields(cfg)
