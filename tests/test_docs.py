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
