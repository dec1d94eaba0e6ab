"""The README's Python API example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_python_api_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1, "the README has one Python example"
    (tmp_path / "missions").symlink_to(ROOT / "missions")
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), names)
    assert names["sel"].error < 1.1 * names["sel"].pod_floor + 1e-12
    assert (tmp_path / "out" / "plan.json").exists()
    assert np.all(np.isfinite(names["pos"])) and names["plan"].costs["J"] > 0
