"""exports: the facade elevation's rules, and the DXF / IFC / CSV files read back with their own libraries."""
from __future__ import annotations

import copy
import csv
import io
import math

import ezdxf
import ifcopenshell
import ifcopenshell.util.placement
import numpy as np
import pytest

from windowcount.exports.building_csv import BUILDING_CSV_FIELDS, building_csv, building_row
from windowcount.exports.dxf import LAYERS, write_facade_dxf
from windowcount.exports.elevation import FacadeElevation, facade_elevation
from windowcount.exports.ifc import write_facade_ifc

# Two storeys of three windows, ids not 0..5 and listed out of order: every export must go by "id".
# Storey 0's sills 0.9 / 1.0 / 1.1 (median 1.0), storey 1's 4.1 / 4.2 / 4.3 (median 4.2): H = 3.2,
# floor_0 = clip(0, 1.0 - 3.2, 1.0) = 0, floors [0, 3.2]; extent x0 = -5: x shifts by +5.
_BOXES = {  # id: (storey, box_m on the plane)
    5: (1, [0.1, 4.3, 1.5, 5.5]),
    0: (0, [-3.0, 0.9, -1.5, 2.1]),
    7: (1, [3.1, 4.1, 4.5, 5.3]),
    1: (0, [0.0, 1.0, 1.5, 2.2]),
    3: (1, [-2.9, 4.2, -1.5, 5.4]),
    2: (0, [3.0, 1.1, 4.5, 2.3]),
}
# the same boxes in facade coordinates (x + 5, y - 0)
_FACADE = {i: [b[0] + 5.0, b[1], b[2] + 5.0, b[3]] for i, (_, b) in _BOXES.items()}


def _count(**over) -> dict:
    c = {
        "windows": 6, "storeys": 2, "windows_per_storey": [3, 3], "window_to_facade_ratio": 0.1234567,
        "sequence": "flights/bakul_é", "facade_extent_m": [-5.0, 0.0, 6.0, 7.0],
        "unique_windows": [{"id": i, "storey": s, "box_m": list(b)} for i, (s, b) in _BOXES.items()],
        "gps": {"latitude": 17.44567891, "longitude": 78.34912345},
    }
    c.update(over)
    return c


def _zero_count(**over) -> dict:
    return _count(windows=0, storeys=0, windows_per_storey=[], window_to_facade_ratio=None, unique_windows=[],
                  gps=None, **over)


def _shift_y(count: dict, dy: float) -> dict:
    c = copy.deepcopy(count)
    for w in c["unique_windows"]:
        w["box_m"][1] += dy
        w["box_m"][3] += dy
    return c


# --- elevation rules ----------------------------------------------------------------------------

def test_elevation_moves_windows_to_facade_coordinates_by_id():
    e = facade_elevation(_count())
    assert e.window_ids.tolist() == [5, 0, 7, 1, 3, 2]
    assert e.storey_of.tolist() == [1, 0, 1, 0, 1, 0]
    np.testing.assert_allclose(e.windows, [_FACADE[i] for i in e.window_ids.tolist()], atol=1e-9)
    np.testing.assert_allclose(e.storey_floors_m, [0.0, 3.2], atol=1e-9)
    assert e.origin_m == (-5.0, 0.0)
    assert (e.width_m, e.height_m) == (11.0, 7.0)
    assert not e.windows.flags.writeable  # frozen means frozen


def test_floor0_is_the_takeoff_ground_when_the_windows_start_within_a_storey_of_it():
    assert facade_elevation(_shift_y(_count(), 1.5)).origin_m[1] == 0.0  # sill_0 2.5 < H 3.2


def test_floor0_is_a_storey_below_the_lowest_sill_when_the_windows_start_higher():
    e = facade_elevation(_shift_y(_count(), 9.0))  # sill_0 = 10.0, H = 3.2
    assert e.origin_m[1] == pytest.approx(6.8, abs=1e-12)
    assert e.windows[e.window_ids == 0][0].tolist() == pytest.approx([2.0, 0.9 + 9.0 - 6.8, 3.5, 2.1 + 9.0 - 6.8])
    np.testing.assert_allclose(e.storey_floors_m, [0.0, 3.2], atol=1e-9)
    assert e.height_m == pytest.approx(5.5 + 9.0 - 6.8)  # extent y1 = 7 is below the top window: up to it
    e = facade_elevation(_shift_y(_count(facade_extent_m=[-5.0, 0.0, 6.0, 20.0]), 9.0))
    assert e.height_m == pytest.approx(20.0 - 6.8)  # extent y1 - floor_0


def test_floor0_is_the_lowest_sill_when_the_windows_start_below_the_takeoff():
    e = facade_elevation(_shift_y(_count(), -1.5))  # sill_0 = -0.5
    assert e.origin_m[1] == pytest.approx(-0.5)
    assert e.windows[e.window_ids == 1][0, 1] == pytest.approx(0.0)


def test_one_storey_takes_a_three_metre_storey():
    c = _count(unique_windows=[{"id": 4, "storey": 0, "box_m": [0.0, 4.0, 1.0, 5.0]}], facade_extent_m=[0, 0, 2, 6])
    e = facade_elevation(c)
    assert e.origin_m == (0.0, 1.0)  # clip(0, 4 - 3, 4)
    assert e.storey_floors_m.tolist() == [0.0]
    assert e.windows.tolist() == [[0.0, 3.0, 1.0, 4.0]]
    assert e.height_m == 5.0


def test_a_storey_without_windows_is_interpolated_between_its_neighbours():
    c = _count()
    for w in c["unique_windows"]:
        w["storey"] *= 2  # storeys 0 and 2, none left on 1
    e = facade_elevation(c)
    np.testing.assert_allclose(e.storey_floors_m, [0.0, 1.6, 3.2], atol=1e-9)
    assert e.origin_m == (-5.0, 0.0)  # H = 1.6: clip(0, 1.0 - 1.6, 1.0)


def test_x0_from_the_extent_or_from_the_leftmost_window_when_the_extent_is_nan():
    assert facade_elevation(_count()).origin_m[0] == -5.0
    e = facade_elevation(_count(facade_extent_m=[float("nan")] * 4))
    assert e.origin_m == (-3.0, 0.0)
    assert e.windows[e.window_ids == 0][0].tolist() == pytest.approx([0.0, 0.9, 1.5, 2.1])
    assert (e.width_m, e.height_m) == (7.5, 5.5)  # the windows' span, up to the top window
    e = facade_elevation(_count(facade_extent_m=[None] * 4))  # JSON null reads as NaN
    assert e.origin_m == (-3.0, 0.0)


def test_facade_size_wins_but_the_outline_reaches_every_window():
    e = facade_elevation(_count(facade_extent_m=[float("nan")] * 4, facade_size_m=[12.0, 9.0]))
    assert (e.width_m, e.height_m) == (12.0, 9.0)
    e = facade_elevation(_count(facade_size_m=[4.0, 2.0]))  # smaller than the windows
    assert (e.width_m, e.height_m) == (9.5, 5.5)
    e = facade_elevation(_count(facade_extent_m=[-5.0, 0.0, 1.0, 3.0]))
    assert (e.width_m, e.height_m) == (9.5, 5.5)


def test_zero_windows():
    e = facade_elevation(_zero_count())
    assert e.windows.shape == (0, 4) and e.window_ids.shape == (0,) and e.storey_of.shape == (0,)
    assert e.storey_floors_m.shape == (0,)
    assert (e.width_m, e.height_m, e.origin_m) == (11.0, 7.0, (-5.0, 0.0))
    e = facade_elevation(_zero_count(facade_extent_m=[float("nan")] * 4))
    assert (e.width_m, e.height_m) == (0.0, 0.0)
    assert (facade_elevation(_zero_count(facade_size_m=[8.0, 6.0])).width_m, 8.0) == (8.0, 8.0)


def test_bad_input_is_named():
    c = _count()
    del c["unique_windows"][0]["box_m"]
    with pytest.raises(ValueError, match="box_m"):
        facade_elevation(c)
    with pytest.raises(ValueError, match="repeat"):
        FacadeElevation(np.ones((2, 4)) * [0, 0, 1, 1], [3, 3], [0, 0], [0.0], 1.0, 1.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="storey_of"):
        FacadeElevation([[0, 0, 1, 1]], [3], [1], [0.0], 1.0, 1.0, (0.0, 0.0))
    with pytest.raises(ValueError, match=r"windows \[4\]"):
        FacadeElevation([[1, 0, 0, 1]], [4], [0], [0.0], 1.0, 1.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="storey_floors_m"):
        FacadeElevation([[0, 0, 1, 1]], [4], [0], [0.5], 1.0, 1.0, (0.0, 0.0))


# --- DXF ----------------------------------------------------------------------------------------

def _layer(msp, layer: str, kind: str) -> list:
    return list(msp.query(f'{kind}[layer=="{layer}"]'))


def test_dxf_read_back(tmp_path):
    path = write_facade_dxf(tmp_path / "facade.dxf", facade_elevation(_count()))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["facade.dxf"]  # no temp file left
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    assert doc.header["$INSUNITS"] == 6
    assert len({doc.layers.get(name).color for name in LAYERS}) == 4

    (outline,) = _layer(msp, "FACADE", "*")
    assert outline.dxftype() == "LWPOLYLINE" and outline.closed
    assert [tuple(p) for p in outline.get_points("xy")] == [(0, 0), (11, 0), (11, 7), (0, 7)]

    windows = _layer(msp, "WINDOWS", "LWPOLYLINE")
    assert len(windows) == 6 == len(_layer(msp, "WINDOWS", "*")) and all(w.closed for w in windows)
    drawn = {tuple(np.round(np.array(w.get_points("xy")), 9).ravel()) for w in windows}
    expected = {(x0, y0, x1, y0, x1, y1, x0, y1) for x0, y0, x1, y1 in np.round(list(_FACADE.values()), 9).tolist()}
    assert drawn == expected

    storeys = _layer(msp, "STOREYS", "*")
    assert [s.dxftype() for s in storeys] == ["LINE", "LINE"]
    assert sorted(v for s in storeys for v in (s.dxf.start.y, s.dxf.end.y)) == pytest.approx([0.0, 0.0, 3.2, 3.2])
    assert all((s.dxf.start.x, s.dxf.end.x) == (0.0, 11.0) for s in storeys)

    texts = {t.dxf.text: t for t in _layer(msp, "LABELS", "TEXT")}
    assert set(texts) == {"0", "1", "2", "3", "5", "7", "storey 1", "storey 2"}
    align, centre, _ = texts["7"].get_placement()
    assert align.name == "MIDDLE_CENTER" and (centre.x, centre.y) == pytest.approx((8.8, 4.7))
    for n, floor in ((1, 0.0), (2, 3.2)):  # left of the outline, just above its floor line
        at = texts[f"storey {n}"].get_placement()[1]
        assert at.x < 0.0 and floor < at.y < floor + 1.0


def test_dxf_of_zero_windows(tmp_path):
    msp = ezdxf.readfile(write_facade_dxf(tmp_path / "f.dxf", facade_elevation(_zero_count()))).modelspace()
    assert len(_layer(msp, "FACADE", "LWPOLYLINE")) == 1
    assert len(_layer(msp, "WINDOWS", "*")) == len(_layer(msp, "STOREYS", "*")) == len(_layer(msp, "LABELS", "*")) == 0


# --- IFC ----------------------------------------------------------------------------------------

def test_ifc_read_back(tmp_path):
    path = write_facade_ifc(tmp_path / "facade.ifc", facade_elevation(_count()), "Bakul")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["facade.ifc"]
    model = ifcopenshell.open(path)
    assert model.schema == "IFC4"
    (project,) = model.by_type("IfcProject")
    assert project.Name == "Bakul"
    lengths = [u for u in project.UnitsInContext.Units if u.UnitType == "LENGTHUNIT"]
    assert [(u.Prefix, u.Name) for u in lengths] == [(None, "METRE")]
    (site,), (building,) = model.by_type("IfcSite"), model.by_type("IfcBuilding")
    assert site.Decomposes[0].RelatingObject == project and building.Decomposes[0].RelatingObject == site

    storeys = model.by_type("IfcBuildingStorey")
    assert sorted((s.Name, round(s.Elevation, 9)) for s in storeys) == [("Storey 1", 0.0), ("Storey 2", 3.2)]
    assert all(s.Decomposes[0].RelatingObject == building for s in storeys)
    by_name = {s.Name: s for s in storeys}
    assert ifcopenshell.util.placement.get_local_placement(by_name["Storey 2"].ObjectPlacement)[2, 3] == \
        pytest.approx(3.2)

    windows = model.by_type("IfcWindow")
    assert sorted(int(w.Tag) for w in windows) == [0, 1, 2, 3, 5, 7]
    for w in windows:
        i = int(w.Tag)
        storey, (x0, y0, x1, y1) = _BOXES[i][0], _FACADE[i]
        assert w.Name == f"Window {i}"
        assert (w.OverallWidth, w.OverallHeight) == pytest.approx((x1 - x0, y1 - y0))
        (rel,) = w.ContainedInStructure
        assert rel.RelatingStructure.Name == f"Storey {storey + 1}"
        assert w.ObjectPlacement.PlacementRelTo == rel.RelatingStructure.ObjectPlacement
        relative = ifcopenshell.util.placement.get_axis2placement(w.ObjectPlacement.RelativePlacement)
        floor = [0.0, 3.2][storey]
        assert relative[:3, 3].tolist() == pytest.approx([x0, 0.0, y0 - floor])
        np.testing.assert_allclose(relative[:3, :3], np.eye(3), atol=1e-12)  # the facade stays the XZ plane
        assert w.Representation is not None


def test_ifc_of_zero_windows(tmp_path):
    model = ifcopenshell.open(write_facade_ifc(tmp_path / "f.ifc", facade_elevation(_zero_count()), "empty"))
    assert model.schema == "IFC4"
    assert len(model.by_type("IfcWindow")) == len(model.by_type("IfcBuildingStorey")) == 0
    assert len(model.by_type("IfcBuilding")) == 1


# --- building CSV -------------------------------------------------------------------------------

def _rows(data: bytes) -> list[dict]:
    reader = csv.DictReader(io.StringIO(data.decode("utf-8")))
    assert tuple(reader.fieldnames) == BUILDING_CSV_FIELDS
    return list(reader)


def test_building_csv_rows():
    c, z = _count(), _zero_count(sequence="flights/empty", facade_extent_m=[0.0, 0.0, 10.123456, 5.0])
    data = building_csv([building_row(c, facade_elevation(c)), building_row(z, facade_elevation(z))])
    first, second = _rows(data)
    assert first == {"sequence": "flights/bakul_é", "numstories": "2", "building:levels": "2", "windows": "6",
                     "window_to_wall_ratio": "0.123457", "facade_width_m": "11.0", "facade_height_m": "7.0",
                     "latitude": "17.445679", "longitude": "78.349123"}
    assert second == {"sequence": "flights/empty", "numstories": "0", "building:levels": "0", "windows": "0",
                      "window_to_wall_ratio": "", "facade_width_m": "10.1235", "facade_height_m": "5.0",
                      "latitude": "", "longitude": ""}


def test_building_csv_rejects_unknown_columns():
    with pytest.raises(ValueError):
        building_csv([{"sequence": "a", "floors": 3}])
    assert _rows(building_csv([])) == []
    assert math.isclose(float(_rows(building_csv([{"window_to_wall_ratio": 0.5}]))[0]["window_to_wall_ratio"]), 0.5)
