"""Build hook: compiles the adaptive estimator's batch kernel (Cython) into the wheel.

``src/tiltcan/estimation/batch/_adaptive_kernel.pyx`` is the hot loop of the adaptive
primary's batch twin (``tiltcan process``); without it the twin feeds every sample to the
streaming estimator's own methods: bit-identical, and slower for that step (docs/estimators.md).
A machine without a C compiler still installs: the hook warns and the wheel stays pure Python. ``TILTCAN_REQUIRE_KERNEL=1``
makes a failed build an error instead (.ci/run sets it).

Editable installs (``pip install -e``, what ``make venv`` does) get the module next to its
source, where the editable path finds it (ignored by git); wheels get it force-included.
"""

from __future__ import annotations

import os
import shutil
import sysconfig
import tempfile
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

ROOT = Path(__file__).resolve().parent
PACKAGE_DIR = "tiltcan/estimation/batch"
NAME = "tiltcan.estimation.batch._adaptive_kernel"
SOURCE = ROOT / "src" / PACKAGE_DIR / "_adaptive_kernel.pyx"
# every compiled module: (package folder, module name, source); the turn pass's loop too
# (tiltcan.offline.turn), built and falling back the same way
KERNELS = ((PACKAGE_DIR, NAME, SOURCE),
           ("tiltcan/offline", "tiltcan.offline._turn_kernel", ROOT / "src" / "tiltcan/offline/_turn_kernel.pyx"))
# no fused multiply-add: every operation rounds as CPython's float arithmetic does
# and sin/cos the libm calls math.sin/math.cos make (GCC would otherwise merge a pair into sincos)
CFLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-builtin-sin", "-fno-builtin-cos"]


def _compile(build_dir: Path) -> list[tuple[str, Path]]:
    """The extension modules of KERNELS built in ``build_dir``: (package folder, path) each."""
    from Cython.Build import cythonize
    from setuptools import Distribution, Extension
    from setuptools.command.build_ext import build_ext

    exts = [Extension(name, [str(source)], extra_compile_args=CFLAGS) for _, name, source in KERNELS]
    modules = cythonize(exts, build_dir=str(build_dir / "c"), quiet=True, language_level=3)
    cmd = build_ext(Distribution({"ext_modules": modules}))
    cmd.build_lib, cmd.build_temp = str(build_dir / "lib"), str(build_dir / "tmp")
    cmd.ensure_finalized()
    cmd.run()
    return [(folder, Path(cmd.get_ext_fullpath(name))) for folder, name, _ in KERNELS]


def _failures() -> tuple[type[BaseException], ...]:
    """What a missing or failing toolchain raises (and nothing else: a bug in this hook is an error)."""
    failures: list[type[BaseException]] = [ImportError, OSError]
    try:
        from Cython.Compiler.Errors import CompileError
        from setuptools.errors import BaseError, CCompilerError
    except ImportError:
        return tuple(failures)
    return (*failures, CompileError, BaseError, CCompilerError)


class KernelBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    _tmp: Path | None = None

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel":
            return
        if version == "editable":  # an old build next to the source must not outlive a failed rebuild
            for folder, name, _ in KERNELS:
                for stale in (ROOT / "src" / folder).glob(name.rsplit(".", 1)[1] + ".*.so"):
                    stale.unlink()
        self._tmp = tmp = Path(tempfile.mkdtemp(prefix="tiltcan-kernel-"))
        try:
            built = _compile(tmp)
        except _failures() as exc:  # no compiler or no Cython: the streaming methods stay correct
            shutil.rmtree(tmp, ignore_errors=True)
            if os.environ.get("TILTCAN_REQUIRE_KERNEL") == "1":
                raise RuntimeError(f"building {SOURCE.name} failed: {exc}") from exc
            self.app.display_warning(f"tiltcan: {SOURCE.name} not compiled ({exc}); process feeds the estimator sample by sample")
            return
        for folder, path in built:
            target = f"{folder}/{path.name}"
            if version == "editable":
                shutil.copy2(path, ROOT / "src" / target)
            else:
                build_data["force_include"][str(path)] = target  # read when the wheel is written
            self.app.display_info(f"tiltcan: compiled {target} ({sysconfig.get_platform()})")
        build_data["pure_python"] = False
        build_data["infer_tag"] = True

    def finalize(self, version: str, build_data: dict[str, Any], artifact_path: str) -> None:
        if self._tmp is not None:  # the wheel is written: the build directory is no longer read
            shutil.rmtree(self._tmp, ignore_errors=True)
