"""The wheel carries lyapmj's kernels compiled for the machine that builds it.

Everything else about the package is in pyproject.toml. After the package's
files are copied into the build folder, ``lyapmj._kernels.compile_all`` runs
there and leaves numba's cache beside them (``__pycache__/*.nbi, *.nbc``), so
the installed package's first command loads its kernels rather than waiting
minutes for the compiler. Set ``LYAPMJ_NO_PREBUILD=1`` to skip it (the kernels
then compile on first use). An editable install compiles on first use too."""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py


class BuildPy(build_py):
    def run(self):
        super().run()
        if self.editable_mode or os.environ.get("LYAPMJ_NO_PREBUILD"):
            return
        lib = Path(self.build_lib).resolve()
        print("lyapmj: compiling the kernels into the wheel (a few minutes on two cores)", file=sys.stderr)
        # before the build environment's own paths (pip's isolation puts them on PYTHONPATH)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(lib), os.environ.get("PYTHONPATH")) if p))
        done = subprocess.run([sys.executable, "-c", "from lyapmj._kernels import compile_all; compile_all()"],
                              cwd=lib, env=env)
        if done.returncode != 0:
            # a wheel without its kernels still works: they compile on first use
            print("lyapmj: warning: the kernels did not compile at install; they will on first use",
                  file=sys.stderr)
            for f in lib.rglob("__pycache__/*.nb[ic]"):
                f.unlink()


class CompiledDistribution(Distribution):
    def has_ext_modules(self):
        # machine code inside: a wheel for this platform and Python, not "any"
        return True


setup(cmdclass={"build_py": BuildPy}, distclass=CompiledDistribution)
