"""Arrows run down: every import of a windowcount module goes to a lower floor of the house
(README "Structure"), never up or sideways between stages, and no library imports an entry point."""
import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
FLOORS = {  # room -> floor; a room is a package (folder) or a bottom-floor module
    **dict.fromkeys(["structures", "geometry", "camera", "image_io", "atomic_io", "config", "drawing", "progress", "provenance", "detections_csv", "rows", "text_io", "hardware", "prefetch", "natural_sort", ""], 0),
    **dict.fromkeys(["codec", "eval", "mapping", "postproc", "flights"], 1),
    **dict.fromkeys(["synthetic", "exports", "report"], 2),
    **dict.fromkeys(["datasets", "models"], 3),
    "pipelines": 4,
    "cli": 5,
    "__main__": 6,
}


def _room(parts: list[str]) -> str:
    return parts[0] if parts else ""


def _imports(path: Path):
    return _imports_of(path.read_text(), path.relative_to(SRC).with_suffix("").parts)


def _imports_of(text: str, rel: tuple[str, ...]):
    """Absolute module names a file imports (relative imports resolved against its package)."""
    package = ["windowcount", *rel[:-1]]  # __init__.py's package is its folder too
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = package[: len(package) - (node.level - 1)]
            if node.module:
                yield ".".join([*base, node.module]), node.lineno
            else:  # from . import a, b: each name is a module of the package
                for a in node.names:
                    yield ".".join([*base, a.name]), node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno


def test_every_room_has_a_floor():
    rooms = {p.stem if p.is_file() else p.name for p in SRC.iterdir() if (p.suffix == ".py" or (p / "__init__.py").is_file())}
    rooms = {"" if r == "__init__" else r for r in rooms}
    assert rooms <= set(FLOORS), sorted(rooms - set(FLOORS))


def test_relative_imports_are_resolved():
    """An upward import written relatively is caught as well."""
    text = "from ..pipelines import counting\nfrom . import merge\nfrom .plane import x\n"
    names = [m for m, _ in _imports_of(text, ("mapping", "probe"))]
    assert names == ["windowcount.pipelines", "windowcount.mapping.merge", "windowcount.mapping.plane"]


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
