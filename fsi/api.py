"""Python API: build and run scenes by name.

Example::

    import fsi
    res = fsi.run("dam-break", out="results/db", dp=0.02, t_end=0.5)
    print(res.results["front_final_m"])
"""

from __future__ import annotations

from typing import Any

from . import runner, scenes
from .params import resolve
from .scene import Scene


def parameters(name: str):
    """The parameter list (fsi.params.Param) of scene ``name``."""
    return scenes.get(name).PARAMS


def build_scene(name: str, **overrides: Any) -> Scene:
    """Validate ``overrides`` against the scene's parameters and build it (no time stepping)."""
    mod = scenes.get(name)
    values = resolve(mod.PARAMS, overrides)
    return mod.build(values)


def run(name: str, out=None, progress: bool | None = None, **overrides: Any) -> runner.RunResult:
    """Build scene ``name`` with ``overrides`` and run it; outputs go to ``out`` if given."""
    scene = build_scene(name, **overrides)
    return runner.run(scene, out, progress=progress)
