"""examples/notebook_style.py runs from a clean working directory and writes its figure."""

import os
import subprocess
import sys

from conftest import SOURCE_DIR

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_notebook_example_writes_its_png(tmp_path):
    out = tmp_path / "figures" / "notebook.png"
    result = subprocess.run(
        [sys.executable, str(SOURCE_DIR / "examples" / "notebook_style.py"), "--resolution", "64", "--frames", "6",
         "--out", str(out)],
        capture_output=True, text=True, cwd=tmp_path, env=dict(os.environ), timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert out.read_bytes()[:8] == PNG_SIGNATURE and out.stat().st_size > 10_000
    assert [p.name for p in out.parent.iterdir()] == ["notebook.png"], "no temporary file left behind"
    # The table of the four control points is printed, each with a status.
    assert sum(line.strip()[:1] in "1234" and "ok" in line for line in result.stdout.splitlines()) >= 4, result.stdout
