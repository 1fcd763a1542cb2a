"""docs/plugins.md's tutorial builds a plugin that works: its files, taken from the page, pass the conformance
suite and answer the CLI as the page says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from egosim.testing.services import egosim_command

DOC = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"
FILE = re.compile(r"<!-- tutorial-file: (\S+) -->\n```\w*\n(.*?)```", re.S)


def _build(tmp_path: Path) -> dict[str, str]:
    """The tutorial's files under tmp_path/elbows, and an entry point for them (as `pip install -e` would)."""
    files = dict(FILE.findall(DOC.read_text()))
    assert set(files) == {"pyproject.toml", "egosim_elbows/manifest.py", "egosim_elbows/body.py",
                          "tests/test_conformance.py"}, sorted(files)
    root = tmp_path / "elbows"
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    (root / "egosim_elbows" / "__init__.py").write_text("")
    name, value = re.search(r'\[project.entry-points."egosim.embodiments"\]\n(\w+) = "(.+)"\n',
                            files["pyproject.toml"]).groups()
    dist = tmp_path / "site" / "egosim_embodiment_elbows-0.1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: egosim-embodiment-elbows\nVersion: 0.1.0\n")
    (dist / "entry_points.txt").write_text(f"[egosim.embodiments]\n{name} = {value}\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(root)])}


def test_the_tutorial_plugin_passes_the_conformance_suite(tmp_path):
    env = _build(tmp_path)
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                          "--rootdir", str(tmp_path / "elbows"), str(tmp_path / "elbows" / "tests")],
                         capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert re.search(r"\b1[0-9] passed", out.stdout) and "failed" not in out.stdout, out.stdout[-2000:]


def test_the_tutorial_plugin_answers_the_cli_as_documented(tmp_path):
    env = _build(tmp_path)
    listed = subprocess.run([*egosim_command(), "plugins", "--options", "elbows"], capture_output=True, text=True,
                            timeout=120, env=env)
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.strip() in DOC.read_text(), listed.stdout
    sample = str(Path(__import__("egosim.samples").samples.__file__).parent / "synthetic_infant.npz")
    bad = subprocess.run([*egosim_command(), "retarget", sample, "--embodiment", "elbows", "--out",
                          str(tmp_path / "out"), "--option", "smoothing_frames=0"], capture_output=True, text=True,
                         timeout=300, env=env)
    assert bad.returncode == 2 and bad.stderr.strip() in DOC.read_text(), bad.stderr
