"""Arrows run down: every import of a windowcount module goes to a lower floor of the house
(README "Structure"), never up or sideways between stages, and no library imports an entry point."""
import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
FLOORS = {  # room -> floor; a room is a package (folder) or a bottom-floor module
    **dict.fromkeys(["structures", "geometry", "camera", "image_io", "atomic_io", "config", "provenance", "detections_csv", "rows", ""], 0),
    **dict.fromkeys(["codec", "eval", "mapping", "postproc", "flights"], 1),
    "synthetic": 2,
    **dict.fromkeys(["datasets", "models"], 3),
    "pipelines": 4,
    "cli": 5,
    "__main__": 6,
}


def _room(parts: list[str]) -> str:
    return parts[0] if parts else ""


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno


def test_every_room_has_a_floor():
    rooms = {p.stem if p.is_file() else p.name for p in SRC.iterdir() if (p.suffix == ".py" or (p / "__init__.py").is_file())}
    rooms = {"" if r == "__init__" else r for r in rooms}
    assert rooms <= set(FLOORS), sorted(rooms - set(FLOORS))


def test_imports_run_down():
    bad = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).with_suffix("").parts
        me = _room(list(rel[:-1]) if len(rel) > 1 else ([] if rel[0] == "__init__" else [rel[0]]))
        for mod, line in _imports(path):
            if mod in ("count", "train", "evaluate"):
                bad.append(f"{path.relative_to(SRC)}:{line} imports the entry point {mod}")
            if not mod.startswith("windowcount"):
                continue
            target = _room(mod.split(".")[1:2])
            if target == me:
                continue
            if not (FLOORS[target] < FLOORS[me] or FLOORS[me] == FLOORS[target] == 0):
                bad.append(f"{path.relative_to(SRC)}:{line} ({me}, floor {FLOORS[me]}) imports {mod} (floor {FLOORS[target]})")
    assert not bad, "\n".join(bad)
