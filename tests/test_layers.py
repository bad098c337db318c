"""The layers the code shows: the core never imports the app; the app holds no protocol logic."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _modules(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_the_core_never_imports_the_app():
    bad = {
        str(p.relative_to(ROOT)): sorted(m for m in _imports(p) if m.split(".")[0] == "app")
        for p in _modules("graspbench_core")
    }
    assert {k: v for k, v in bad.items() if v} == {}


PROTOCOL_NAMES = re.compile(
    r"(^|_)(plan|plans|trials|row|build_rows|make_rows|build_library|evaluate_instance)$"
)
"""Names of functions that build trial plans or results rows: protocol logic, core only."""


def test_the_app_builds_no_trial_plans_or_rows_of_its_own():
    defined = {}
    for p in _modules("app"):
        tree = ast.parse(p.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and PROTOCOL_NAMES.search(
                node.name
            ):
                defined.setdefault(str(p.relative_to(ROOT)), []).append(node.name)
    assert defined == {}, "protocol logic belongs in graspbench_core.protocol"
    # ... and the inspector's evaluation runs the core's plans
    live = _imports(ROOT / "app" / "model" / "live.py")
    assert "graspbench_core.stages" in live  # the runner's stage sequence, not a copy


def test_the_app_is_model_workers_view():
    """The inspector's layers: the model (no GUI) never imports the view; the workers import
    neither the model nor the view."""
    wrong = {}
    for layer, banned in (("model", ("app.view",)), ("workers", ("app.model", "app.view"))):
        for p in _modules(f"app/{layer}"):
            bad = sorted(m for m in _imports(p) if m.startswith(banned))
            if bad:
                wrong[str(p.relative_to(ROOT))] = bad
    assert wrong == {}


def test_the_pattern_catches_what_it_should():
    for name in ("trial_row", "missed_row", "library_trials", "gt_trials", "_plan", "build_rows"):
        assert PROTOCOL_NAMES.search(name), name
    for name in ("row_context", "evaluate_candidates", "known_rows", "record_rows", "frame"):
        assert not PROTOCOL_NAMES.search(name), name


def test_every_package_of_the_tree_is_in_the_wheel():
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapped = {v: k for k, v in cfg.get("package-dir", {}).items()}
    found = set()
    for init in [*ROOT.glob("graspbench_core/**/__init__.py"), *ROOT.glob("app/**/__init__.py")]:
        found.add(".".join(init.parent.relative_to(ROOT).parts))
    found |= {mapped[d] for d in mapped if (ROOT / d / "__init__.py").is_file()}
    assert found == listed


def _module_level_imports(path: Path, package: str) -> set[str]:
    """Modules of ``graspbench_core`` that ``path`` imports at module level (not lazily inside a
    function, not under ``TYPE_CHECKING``), as dotted names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
                names = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                names = [node.module or ""]
            out |= {n for n in names if n.startswith("graspbench_core")}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("graspbench_core")}
    return out


def test_the_core_has_no_import_cycle_at_module_level():
    graph: dict[str, set[str]] = {}
    for p in _modules("graspbench_core"):
        rel = p.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        package = name if rel.name == "__init__" else name.rsplit(".", 1)[0]
        graph[name] = _module_level_imports(p, package)
    graph = {k: {d for d in v if d in graph and d != k} for k, v in graph.items()}
    # a submodule importing its own parent package (``from .. import __version__``) is no
    # cycle: the packages' __init__ modules re-export lazily
    for k in graph:
        graph[k] = {d for d in graph[k] if not k.startswith(d + ".")}
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(n: str, stack: list[str]) -> bool:
        state[n] = 1
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                cycle.extend([*stack[stack.index(d) :], d] if d in stack else [n, d])
                return True
            if d not in state and visit(d, [*stack, d]):
                return True
        state[n] = 2
        return False

    for n in sorted(graph):
        if n not in state and visit(n, [n]):
            break
    assert not cycle, " -> ".join(cycle)


def test_quaternion_conversions_live_in_transforms():
    """PROTOCOL.md: convert quaternions in exactly one module."""
    calls = "getMatrixFromQuaternion|getQuaternionFromEuler|getEulerFromQuaternion"
    pattern = re.compile(rf"\b({calls})\(")
    outside = [
        str(p.relative_to(ROOT))
        for p in [*_modules("graspbench_core"), *_modules("app")]
        if p.name != "transforms.py" and pattern.search(p.read_text(encoding="utf-8"))
    ]
    assert outside == []
