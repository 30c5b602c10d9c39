"""The README's Python blocks run as written, each from an empty temporary folder (issue 16).

Each ```python block is a script of its own (the README writes them so), run in a subprocess with
the temporary folder as its working directory, so a block that relied on the repository's layout
or on a folder that exists only in a clone would fail here. Their run time on one core is
measured in docs/performance.md, not asserted here (a timed test would be a flaky test).
"""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def _id(k, block):
    first = next((l for l in block.splitlines() if "Simulation(" in l or "parameters(" in l), block.splitlines()[0])
    m = re.search(r'(?:Simulation|parameters)\(\s*"?([A-Za-z_]+)', first)
    return f"{k}-{m.group(1) if m else 'block'}"


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 5  # API, parameters, own scene, logs, bridge


@pytest.mark.parametrize("block", BLOCKS, ids=[_id(k, b) for k, b in enumerate(BLOCKS)])
def test_readme_block_runs_from_an_empty_folder(block, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(block)
    work = tmp_path / "work"
    work.mkdir()
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=work, timeout=900)
    assert r.returncode == 0, f"README block failed:\n{block}\n--- stderr:\n{r.stderr[-4000:]}"
    assert "Traceback" not in r.stderr
    assert "Warning" not in r.stderr, r.stderr[-2000:]  # e.g. the bridge's "no log has been released yet"
    for path in re.findall(r'"(out/[^"]+\.h5)"', block):  # the files a block says it writes are where it says
        assert (work / path).is_file(), path
    if "Recorder(\"out\")" in block:
        assert any((work / "out").glob("*.usdc")) and any((work / "out").glob("*.h5"))
