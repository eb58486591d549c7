"""Builds forcefield._forcefield with the project's CMake build and installs the package.

pip runs this for `pip install --no-build-isolation --no-index ./python/module`. The extension is the
CMake target forcefield_python; this file only drives CMake and copies the result, so the module an
install gets is the one the test suite tests. Environment:
  FORCEFIELD_BUILD_DIR   an existing CMake build tree of this source tree to build the target in,
                         absolute or relative to the repository root (default: a fresh one under
                         setuptools' build_temp: a full build, minutes)
  FORCEFIELD_SOURCE_DIR  the repository root (default: two folders up from this file)
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
SOURCE_DIR = Path(os.environ.get("FORCEFIELD_SOURCE_DIR", HERE.parent.parent)).resolve()


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = os.environ.get("FORCEFIELD_BUILD_DIR")
        if build_dir:
            # pip runs this from the package folder: a relative path is taken from the repository root.
            build_dir = Path(build_dir) if Path(build_dir).is_absolute() else SOURCE_DIR / build_dir
            build_dir = build_dir.resolve()
            if not (build_dir / "CMakeCache.txt").is_file():
                raise RuntimeError(f"FORCEFIELD_BUILD_DIR={build_dir} is not a CMake build tree")
        else:
            build_dir = Path(self.build_temp).resolve() / "cmake"
            if not (SOURCE_DIR / "CMakeLists.txt").is_file():
                raise RuntimeError(f"{SOURCE_DIR} is not the forcefield source tree (set FORCEFIELD_SOURCE_DIR)")
            subprocess.check_call(
                ["cmake", "-S", str(SOURCE_DIR), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=RelWithDebInfo",
                 "-DFORCEFIELD_BUILD_TESTS=OFF", "-DFORCEFIELD_BUILD_BENCHMARKS=OFF",
                 "-DFORCEFIELD_BUILD_PYTHON=ON", f"-DPython3_EXECUTABLE={sys.executable}"])
        subprocess.check_call(["cmake", "--build", str(build_dir), "--target", "forcefield_python",
                               "-j", str(os.cpu_count() or 1)])
        built = sorted((build_dir / "python" / "forcefield").glob("_forcefield*.so"))
        if not built:
            raise RuntimeError(f"the build left no _forcefield*.so in {build_dir}/python/forcefield")
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(built[0], target)


setup(ext_modules=[Extension("forcefield._forcefield", sources=[])], cmdclass={"build_ext": CMakeBuild})
