"""The module installs into a venv from the source tree without the network (pip --no-index,
--no-build-isolation: Debian's setuptools), and the installed copy works outside the source and
build trees. setup.py builds the CMake target in FORCEFIELD_BUILD_DIR (the tested build tree),
so only the copy step runs here."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import SOURCE_DIR

BUILD_DIR = os.environ.get("FORCEFIELD_BUILD_DIR")


@pytest.mark.skipif(not BUILD_DIR, reason="FORCEFIELD_BUILD_DIR is set by CTest")
def test_pip_installs_the_module_into_a_venv_offline(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    # pip builds in the folder it is given: a copy, so nothing is written into the source tree.
    source = tmp_path / "module"
    shutil.copytree(SOURCE_DIR / "python" / "module", source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(FORCEFIELD_BUILD_DIR=BUILD_DIR, FORCEFIELD_SOURCE_DIR=str(SOURCE_DIR), PIP_NO_INDEX="1",
               PIP_DISABLE_PIP_VERSION_CHECK="1")
    result = subprocess.run([str(python), "-m", "pip", "install", "--no-build-isolation", "--no-index", str(source)],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    check = (
        "import forcefield, numpy as np, pathlib\n"
        "print(pathlib.Path(forcefield.__file__).resolve())\n"
        "e = forcefield.Engine()\n"
        "v = forcefield.Volume(e, 32, 0.02, (-0.32, -0.32, 0.5), 0.06)\n"
        "d = np.full((48, 64), 1.0, np.float32)\n"
        "v.integrate(d, (50.0, 50.0, 31.5, 23.5), np.eye(4))\n"
        "assert v.frames_integrated == 1 and (v.weight() > 0).any()\n"
        "assert pathlib.Path(forcefield.__file__).with_name('_forcefield.pyi').is_file()\n"
        "assert pathlib.Path(forcefield.__file__).with_name('py.typed').is_file()\n"
    )
    result = subprocess.run([str(python), "-c", check], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    installed = Path(result.stdout.strip().splitlines()[0])
    assert str(installed).startswith(str(venv.resolve())), installed
