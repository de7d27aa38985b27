"""docs/architecture.md stays true to the source tree: its module list names every source file (and only
files that exist), and every Python name it writes as `module.name` or `Class.name` exists."""

from __future__ import annotations

import fnmatch
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
PACKAGES = ("actuator", "control", "sims", "models")
SUFFIXES = {".py", ".c", ".h", ".xml", ".toml"}
#: classes named in the doc that are not orthosim's
FOREIGN_CLASSES = {"Batch"}
#: dotted names that are not Python's (the plugin's MuJoCo name)
NOT_PYTHON = {"orthosim.pneumatic"}
#: a dotted token ending in one of these is a file name, not a Python name
FILE_PARTS = {"rrd", "csv", "json", "toml", "py", "xml", "mjb", "partial", "so", "md", "c", "txt"}


def _backticked(text: str) -> list[str]:
    return re.findall(r"`([^`\n]+)`", text)


def _section(title_start: str) -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index(title_start)
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def _source_files() -> list[str]:
    files = []
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*"):
            rel = path.relative_to(ROOT)
            if (path.is_file() and path.suffix in SUFFIXES
                    and not any(part.startswith((".", "__pycache__", "build")) for part in rel.parts)):
                files.append(rel.as_posix())
    return sorted(files)


def _entries() -> list[str]:
    """The paths and globs the module list names."""
    return [t for t in _backticked(_section("## Modules"))
            if "/" in t or Path(t).suffix in SUFFIXES]


def test_module_list_names_every_source_file():
    entries = _entries()
    missing = [f for f in _source_files() if not any(fnmatch.fnmatch(f, e) for e in entries)]
    assert not missing, f"docs/architecture.md, Modules: not listed: {missing}"


def test_module_list_names_only_files_that_exist():
    absent = [e for e in _entries() if not any(ROOT.glob(e.rstrip("/")))]
    assert not absent, f"docs/architecture.md, Modules: no such file: {absent}"


def _orthosim_modules() -> dict[str, object]:
    """Every importable module of orthosim's packages and their subpackages, by short name (`loop`,
    `control`, `engine`, …)."""
    modules: dict[str, object] = {}
    for package in ("actuator", "control", "sims"):
        modules[package] = importlib.import_module(f"orthosim.{package}")
        # (not the compiled plugin library, nor scripts in data folders: only folders with an __init__.py)
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            if not all((ROOT / parent / "__init__.py").is_file() for parent in rel.parents if parent.parts):
                continue
            name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            short = name.rsplit(".", 1)[-1]
            assert short not in modules or name == package, f"two modules named {short}"
            modules[short] = importlib.import_module(f"orthosim.{name}")
    return modules


def _resolve(obj, parts: list[str]) -> bool:
    for part in parts:
        if not hasattr(obj, part):
            return False
        obj = getattr(obj, part)
    return True


def test_every_python_name_exists():
    modules = _orthosim_modules()
    classes: dict[str, list] = {}
    for module in modules.values():
        for name, value in vars(module).items():
            if isinstance(value, type):
                classes.setdefault(name, []).append(value)
    wrong = []
    for token in _backticked(DOC.read_text(encoding="utf-8")):
        name = token.removesuffix("()")
        if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)+", name):
            continue
        first, *rest = name.split(".")
        if FILE_PARTS & set(rest) or name in NOT_PYTHON:
            continue
        if first == "orthosim":
            try:
                importlib.import_module(name)
            except ImportError:
                wrong.append(token)
        elif first in modules:
            if not _resolve(modules[first], rest):
                wrong.append(token)
        elif first[0].isupper() and first not in FOREIGN_CLASSES:
            if not any(_resolve(cls, rest) for cls in classes.get(first, [])):
                wrong.append(token)
    assert not wrong, f"docs/architecture.md names what does not exist: {wrong}"


@pytest.mark.parametrize("name", ["pneumatic_init", "read_config", "check_model", "pneumatic_act_dot",
                                  "pneumatic_compute", "own_step"])
def test_plugin_functions_named_exist(name):
    doc = DOC.read_text(encoding="utf-8")
    source = (ROOT / "actuator" / "src" / "pneumatic.c").read_text(encoding="utf-8")
    if f"`{name}`" in doc:
        assert re.search(rf"\b{name}\s*\(", source), name
