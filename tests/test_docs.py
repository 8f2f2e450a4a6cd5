"""The documents stay true to the code: the README's observation table is the layout's own rendering, links
inside the repository resolve, and the user guide carries no history."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import pursuit_env
from pursuit_env.observations import pursuer_layout

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_readme_observation_table_is_the_layout():
    table = pursuer_layout(pursuit_env.load_scenario("paper")).table()
    assert table in (ROOT / "README.md").read_text()


def test_readme_is_a_user_guide():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 330
    assert not re.search(r"`[0-9a-f]{7,40}`", text), "commit hashes belong in git, not in the README"
    assert "http://" not in text and "https://" not in text, "the README links nothing outside the repository"


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.name)
def test_relative_links_resolve(document):
    missing = []
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", document.read_text()):
        if "://" not in target and not (document.parent / target).exists():
            missing.append(target)
    assert not missing, f"{document.name} links to missing files: {missing}"


def test_ci_runs_exactly_the_readme_test_command():
    commands = re.findall(r"```bash\n(.+?)\n```", (ROOT / "README.md").read_text())
    assert len(commands) >= 2 and "pytest" in commands[1]
    assert commands[1] in (ROOT / ".ci" / "run").read_text().splitlines()


def _project_namespace() -> tuple[dict[str, object], dict[str, object]]:
    """``(modules by short and full name, top-level classes and functions by name)`` of the three packages."""
    import importlib
    import inspect

    modules, names = {}, {}
    for package in ("pursuit_env", "baselines", "train"):
        for path in sorted((ROOT / package).glob("*.py")):
            full = package if path.stem == "__init__" else f"{package}.{path.stem}"
            module = importlib.import_module(full)
            modules[full] = module
            if package == "baselines" and path.stem != "__init__":
                modules[path.stem] = module  # the paper map names baselines' modules without the package
            for name, obj in vars(module).items():
                if (inspect.isclass(obj) or inspect.isfunction(obj)) and obj.__module__ == full:
                    names[name] = obj
    return modules, names


def _resolve(token: str, modules: dict[str, object], names: dict[str, object]) -> bool:
    parts = token.split(".")
    for k in range(len(parts), 0, -1):  # the longest prefix that names a module, else a class or function
        head = ".".join(parts[:k])
        obj = modules.get(head) or (names.get(head) if k == 1 else None)
        if obj is not None:
            for part in parts[k:]:
                if not hasattr(obj, part) and not _instance_attribute(obj, part):
                    return False
                obj = getattr(obj, part, None)
            return True
    return False


def _instance_attribute(cls: object, name: str) -> bool:
    """Whether class ``cls`` declares ``name`` as a field or sets it on its instances (``self.name = ...``)."""
    import inspect

    if not inspect.isclass(cls):
        return False
    for klass in cls.__mro__:
        if name in getattr(klass, "__annotations__", {}):
            return True
        try:
            if re.search(rf"self\.{name}\b(: [^=]+)? =", inspect.getsource(klass)):
                return True
        except (OSError, TypeError):
            continue
    return False


def test_every_name_in_the_paper_map_exists():
    """Each `module.function` or `Class.method` the paper map names resolves in the code."""
    modules, names = _project_namespace()
    text = (ROOT / "docs" / "paper-map.md").read_text()
    tokens = {t.split("(")[0] for t in re.findall(r"`([A-Za-z_][\w.]*\.[A-Za-z_]\w*)(?:\([^`]*\))?`", text)}
    tokens = {t for t in tokens if t.split(".")[0] in modules or t.split(".")[0] in names}
    missing = sorted(t for t in tokens if not _resolve(t, modules, names))
    assert len(tokens) > 50 and not missing, missing
