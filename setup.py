"""The optional compiled coupling (torsim/run/native/_coupling.cpp) and transient patch step
(torsim/model/contact/_patch.cpp), built by the ordinary install.

Everything else is declared in pyproject.toml. The extension is optional: where it cannot be
built (no C++ compiler, no Python headers), the install warns and goes on, and torsim runs its
Python coupling (torsim/run/native/__init__.py says so once per process). pybind11 (>= 2.10, < 3:
the versions that hand Exudyn the compiled function itself, see docs/performance.md) is a build
requirement in pyproject.toml's [build-system].
"""

from setuptools import setup
from setuptools.command.build_ext import build_ext

try:
    from pybind11.setup_helpers import Pybind11Extension
except ImportError:  # pybind11 missing (a build without the build requirements): no extension
    Pybind11Extension = None


class OptionalBuildExt(build_ext):
    """build_ext that turns a failed compilation into a warning (the extension is optional)."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any build failure: install without it
            self._skip(exc)

    failed: tuple = ()

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            self.failed = (*self.failed, ext.name)
            self._skip(exc)

    def copy_extensions_to_source(self):  # an editable install: only what was built
        every = self.extensions
        self.extensions = [ext for ext in every if ext.name not in self.failed]
        try:
            super().copy_extensions_to_source()
        finally:
            self.extensions = every

    @staticmethod
    def _skip(exc):
        print(
            "WARNING: torsim's compiled coupling was not built "
            f"({type(exc).__name__}: {exc}); torsim will run its Python coupling."
        )


ext_modules = []
if Pybind11Extension is not None:
    ext_modules.append(
        Pybind11Extension(
            "torsim.run.native._coupling",
            ["torsim/run/native/_coupling.cpp"],
            cxx_std=17,
            # the Python coupling's floating-point operations exactly: no fused multiply-add,
            # no value-changing optimisation (bit-identical results, tests/test_native.py)
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
        )
    )
    patch_step = ["torsim/model/contact/_patch.cpp"]  # the transient patch (optional as well)
    ext_modules.append(Pybind11Extension("torsim.model.contact._patch", patch_step, cxx_std=17))
else:
    print("WARNING: pybind11 is not installed; torsim's compiled coupling is not built.")

setup(ext_modules=ext_modules, cmdclass={"build_ext": OptionalBuildExt})
