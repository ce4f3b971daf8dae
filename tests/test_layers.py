"""The architecture, checked: no module imports a module of a higher layer (module-level and
function-local imports alike), Exudyn stays inside the plant, and each concept has one home."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "repro"

#: Layers from the bottom up: a module may import its own layer and those below it. Keys are
#: paths relative to repro/ (a folder stands for every module in it).
LAYERS: list[tuple[str, ...]] = [
    ("__init__.py", "fileio.py", "text.py", "provenance.py", "places.py"),  # plumbing
    ("model",),                                                      # params, plant, arm, sensors
    ("control",),                                                    # computed torque, dampers
    ("loop",),                                                       # trajectories, closed loop
    ("identify",),                                                   # design time: signs, NN gains
    ("runs",),                                                       # store, executors, experiments
    ("analysis",),                                                   # metrics, grid, claims
    ("studies",),                                                    # sweep, Monte Carlo, ...
    ("env",),                                                        # the Gymnasium environment
    ("figures",),                                                    # every plot
    ("report.py", "compare.py", "figure_gates.py"),
    ("pipeline.py",),
    ("cli.py", "cli_common.py", "cli_studies.py", "cli_animate.py", "cli_realtime.py"),
]


def _layer_of(rel: str) -> int:
    for i, members in enumerate(LAYERS):
        for m in members:
            if rel == m or rel.startswith(m + "/"):
                return i
    raise AssertionError(f"repro/{rel} is in no layer of tests/test_layers.py: place it")


def _module_path(name: str) -> str | None:
    """repro.a.b -> the file (relative to repro/) that defines it, or None."""
    parts = name.split(".")[1:]
    if not parts:
        return "__init__.py"
    base = PACKAGE.joinpath(*parts)
    if base.with_suffix(".py").is_file():
        return "/".join(parts) + ".py"
    if (base / "__init__.py").is_file():
        return "/".join(parts) + "/__init__.py"
    return None


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every repro import in the file, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.startswith("repro")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.startswith("repro"):
            out.append((node.lineno, node.module))
            # "from repro.x import y" may import the module repro.x.y
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names
                    if _module_path(f"{node.module}.{a.name}")]
    return out


MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_no_module_imports_upward(path):
    rel = path.relative_to(PACKAGE).as_posix()
    mine = _layer_of(rel)
    upward = []
    for line, name in _imports(path):
        target = _module_path(name)
        if target is None:
            continue
        if _layer_of(target) > mine:
            upward.append(f"line {line}: {name} (layer {_layer_of(target)} > {mine})")
    assert not upward, f"repro/{rel} imports upward: " + "; ".join(upward)


def test_the_check_fails_on_an_upward_import(tmp_path, monkeypatch):
    """The checker itself: a model module importing the store is caught."""
    fake = tmp_path / "repro"
    (fake / "model").mkdir(parents=True)
    (fake / "runs").mkdir()
    for d in ("", "model", "runs"):
        (fake / d / "__init__.py").write_text("")
    (fake / "runs" / "store.py").write_text("")
    bad = fake / "model" / "plant.py"
    bad.write_text("def f():\n    from repro.runs.store import RunStore\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    with pytest.raises(AssertionError, match="imports upward"):
        test_no_module_imports_upward(bad)


def test_exudyn_is_used_only_by_the_plant():
    users = [p.relative_to(PACKAGE).as_posix() for p in MODULES
             if "exudyn" in p.read_text() and "import exudyn" in p.read_text()]
    assert users == ["model/plant.py"]


def test_one_definition_each():
    """One vibration metric, one claim mechanism, one damper list, one eq. 12, one runner."""
    text = {p.relative_to(PACKAGE).as_posix(): p.read_text() for p in MODULES}

    def defining(pattern: str) -> list[str]:
        return sorted(f for f, t in text.items() if pattern in t)

    assert defining("def residual_vibration(") == ["analysis/metrics.py"]
    assert defining("def rms_about_mean(") == ["analysis/metrics.py"]
    assert defining("def evaluate_claim(") == ["analysis/claims.py"]
    assert defining("DAMPERS: dict") == ["control/registry.py"]
    assert defining("def _eq12(") == ["model/sensors.py"]
    assert defining("ProcessPoolExecutor(") == ["runs/executors.py"]
    assert not (PACKAGE.parent / "experiments" / "claims_sweep.toml").exists()


def test_no_two_modules_import_each_other():
    """Each dependency has one direction: no pair of modules imports the other (at any depth,
    function-local and type-checking imports included), so none is an import circle."""
    edges: dict[str, set[str]] = {}
    for path in MODULES:
        rel = path.relative_to(PACKAGE).as_posix()
        targets = {_module_path(name) for _, name in _imports(path)}
        edges[rel] = {t for t in targets if t is not None and t != rel}
    pairs = sorted({tuple(sorted((a, b))) for a, deps in edges.items() for b in deps
                    if a in edges.get(b, set())})
    assert not pairs, "modules importing each other: " + "; ".join(
        f"{a} <-> {b}" for a, b in pairs)
