"""The compiled-code cache: one folder per version of the sources, so an edit anywhere never runs old machine code."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

from pursuit_env import compiled

ROOT = Path(compiled.__file__).resolve().parent.parent


def _copy_packages(to: Path) -> Path:
    for package in compiled.PACKAGES:
        shutil.copytree(ROOT / package, to / package, ignore=shutil.ignore_patterns("__pycache__", "data"))
    return to


def test_the_digest_covers_every_module_of_both_packages(tmp_path):
    digest = compiled.source_digest.__wrapped__  # uncached: the tree changes below
    copy = _copy_packages(tmp_path / "tree")
    assert digest(copy) == compiled.source_digest()
    # an edit to a module that compiled code calls, not the caller's own file: a new digest, so a new cache folder
    solver = copy / "baselines" / "ellipse_solver.py"
    solver.write_text(solver.read_text() + "\n# edited\n")
    assert digest(copy) != compiled.source_digest()
    (copy / "pursuit_env" / "new_module.py").write_text("X = 1\n")
    solver.write_text(solver.read_text().replace("\n# edited\n", ""))
    assert digest(copy) != compiled.source_digest()


def test_machine_code_is_cached_in_the_digest_folder(tmp_path):
    """A fresh process with its cache under ``tmp_path`` writes the cache of a compiled function into
    ``pursuit-env/<digest>`` there and nowhere beside the sources."""
    script = textwrap.dedent(
        """
        import numpy as np
        from pursuit_env.compiled import cache_folder, compiled

        @compiled()
        def double(x):
            return 2.0 * x

        assert double(np.ones(3)).sum() == 6.0
        print(cache_folder())
        """
    )
    module = tmp_path / "probe.py"
    module.write_text(script)
    env = {"PATH": "/usr/bin:/bin", "XDG_CACHE_HOME": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, str(module)], env=env, capture_output=True, text=True, check=True)
    folder = Path(out.stdout.strip())
    assert folder == tmp_path / "cache" / "pursuit-env" / compiled.source_digest()
    assert any(folder.rglob("probe.double-*.nbi"))
    assert not (tmp_path / "__pycache__").exists() or not any((tmp_path / "__pycache__").glob("*.nbi"))
