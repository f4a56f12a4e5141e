"""Keeps a dependency's optional-backend notices out of this project's output.

mujoco-mjx imports its optional Warp backend (`mujoco.mjx.warp`) with `mujoco.mjx` and, where
Warp is not installed, prints "Failed to import warp: ..." and "Failed to import mujoco_warp:
..." on stdout, once per process, before any of this project's own output. This project never
selects that backend (it runs MJX's JAX implementation), so those two lines are noise to every
command. `install()` adds an import hook that runs that one module's import with stdout captured
and writes back every captured line except those notices; nothing of mujoco is changed.
"""
from __future__ import annotations

import contextlib
import importlib.abc
import importlib.util
import io
import sys

WARP_BACKEND = "mujoco.mjx.warp"
WARP_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


class _FilteredLoader(importlib.abc.Loader):
    """Runs the wrapped loader's exec_module with stdout captured, dropping the notice lines."""

    def __init__(self, loader, notices: tuple[str, ...]):
        self._loader = loader
        self._notices = notices

    def __getattr__(self, name):  # resource readers, get_source, ... of the wrapped loader
        return getattr(self._loader, name)

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        captured = io.StringIO()
        try:
            with contextlib.redirect_stdout(captured):
                self._loader.exec_module(module)
        finally:
            kept = [line for line in captured.getvalue().splitlines(keepends=True)
                    if not line.startswith(self._notices)]
            sys.stdout.write("".join(kept))


class QuietImport(importlib.abc.MetaPathFinder):
    """A one-shot finder: the first import of `module` runs with its `notices` lines dropped."""

    def __init__(self, module: str, notices: tuple[str, ...]):
        self.module = module
        self.notices = notices

    def find_spec(self, fullname, path, target=None):
        if fullname != self.module:
            return None
        sys.meta_path.remove(self)  # the module is imported once; the search below must skip us
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _FilteredLoader(spec.loader, self.notices)
        return spec


def install(module: str = WARP_BACKEND, notices: tuple[str, ...] = WARP_NOTICES) -> None:
    """Add the hook for `module`, unless it is imported already or the hook is in place."""
    if module in sys.modules or any(isinstance(f, QuietImport) and f.module == module for f in sys.meta_path):
        return
    sys.meta_path.insert(0, QuietImport(module, notices))
