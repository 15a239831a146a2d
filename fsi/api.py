"""Python API: build and run scenes by name.

Example::

    import fsi
    res = fsi.run("dam-break", out="results/db", dp=0.02, t_end=0.5)
    print(res.results["front_final_m"])
"""

from __future__ import annotations

import inspect
from typing import Any

from . import runner, scenes
from .params import ParameterError, resolve
from .scene import Scene


def parameters(name: str):
    """The parameter list (fsi.params.Param) of scene ``name``."""
    return scenes.get(name).PARAMS


def build_scene(name: str, **overrides: Any) -> Scene:
    """Validate ``overrides`` against the scene's parameters and build it (no time stepping).

    ``solid=`` may be a string (the scene's own choices, e.g. "rigid" or "elastic") or any
    object that meets :class:`coupling.protocols.SolidSolver`: the scene then couples that
    solid instead of its own (scenes with a structure only).

    Raises:
        ParameterError: an unknown parameter, a value out of range, or a solid object for a
            scene without a structure or whose surface does not fit the scene.
    """
    mod = scenes.get(name)
    solid = overrides.get("solid")
    if solid is not None and not isinstance(solid, str):
        overrides = {k: val for k, val in overrides.items() if k != "solid"}
        if "solid" not in inspect.signature(mod.build).parameters:
            raise ParameterError(
                f"scene {name!r} takes no solid object (solid={type(solid).__name__}); "
                "scenes with a structure: " + ", ".join(n for n in scenes.SCENES if _takes_solid(n))
            )
        values = resolve(mod.PARAMS, overrides)
        return mod.build(values, solid=solid)
    values = resolve(mod.PARAMS, overrides)
    return mod.build(values)


def _takes_solid(name: str) -> bool:
    try:
        return "solid" in inspect.signature(scenes.get(name).build).parameters
    except Exception:
        return False


def run(name: str, out=None, progress: bool | None = None, **overrides: Any) -> runner.RunResult:
    """Build scene ``name`` with ``overrides`` and run it; outputs go to ``out`` if given.

    Example, a user's solid in a coupled scene::

        fsi.run("dam-break-column", solid=MySpringColumn(...), t_end=0.5)
    """
    scene = build_scene(name, **overrides)
    return runner.run(scene, out, progress=progress)
