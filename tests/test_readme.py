"""The README's Python example really runs and says what it claims."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def test_readme_example_runs_and_regulates(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README.md has no ```python example"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - our own file
    # The example regulates the panda with Tomei's PD: the error it prints is small.
    err = np.abs(namespace["res"].q[-1] - namespace["q_d"]).max()
    assert err < 1e-3
    assert (tmp_path / "panda_run.npz").exists()


def test_readme_sweep_example_runs_in_workers(tmp_path, monkeypatch):
    """The second example (a gain sweep over worker processes) runs after the first and
    gives, per point, what the same function gives called here."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2, "README.md lost its sweep example"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks[:2]:
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own file
    errors = namespace["errors"]
    assert len(errors) == 6 and all(np.isfinite(e) and e >= 0 for e in errors)
    assert errors[0] == namespace["final_error"](kp=100.0, kd=10.0)
