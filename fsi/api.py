"""Python API: build and run scenes by name.

Example::

    import fsi
    res = fsi.run("dam-break", out="results/db", dp=0.02, t_end=0.5, checkpoint_interval=0.1)
    print(res.results["front_final_m"])
    res = fsi.run(restart="results/db", t_end=1.0)  # go on from its last checkpoint
"""

from __future__ import annotations

import inspect
import pathlib
from typing import Any

from . import checkpoint, runner, scenes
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
    return _build_scene(name, overrides, precompile=False)


def _build_scene(name: str, overrides: dict, precompile: bool) -> Scene:
    """build_scene; with ``precompile`` the cold Numba kernels compile in two processes
    while the scene is built (:mod:`fsi.precompile`, ``fsi.run``)."""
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
        return _build(mod, values, precompile, solid=solid)
    values = resolve(mod.PARAMS, overrides)
    return _build(mod, values, precompile)


def _build(mod, values: dict, precompile: bool, **kw) -> Scene:
    """mod.build(values, **kw), with the cold Numba kernels compiled in two processes
    meanwhile when ``precompile`` (fsi.precompile)."""
    if not precompile:
        return mod.build(values, **kw)
    from . import precompile as pc

    return pc.build(mod, values, lambda: mod.build(values, **kw))


def _takes_solid(name: str) -> bool:
    try:
        return "solid" in inspect.signature(scenes.get(name).build).parameters
    except Exception:
        return False


def restart_scene(run_dir, name: str | None = None, *, _precompile: bool = False,
                  **overrides: Any):  # fmt: skip
    """The scene of the checkpoint in ``run_dir``, built from its stored parameters.

    Args:
        run_dir: a run folder holding ``checkpoint.h5``.
        name: the scene asked for (None: the checkpoint's); must be the checkpoint's.
        overrides: only ``t_end`` (s, after the checkpoint's time) and the guards'
            thresholds ``density_min``, ``density_max``, ``energy_growth`` (each validated
            as for a new run; see :data:`fsi.checkpoint.RESTART_PARAMS`), and ``solid=``
            the same user's solid object when the run coupled one.
        _precompile: compile the cold Numba kernels in two processes while the scene is
            built (:mod:`fsi.precompile`; what ``fsi run --restart`` and ``fsi.run`` do).

    Returns:
        (Scene, fsi.checkpoint.Checkpoint).

    Raises:
        fsi.checkpoint.CheckpointError: no or a corrupt checkpoint, another scene, an
            override outside RESTART_PARAMS, t_end not after the checkpoint's time, a
            user's solid missing (or given for a run that had none).
        fsi.scenes.ParameterError: a threshold out of its allowed range.
    """
    ck = checkpoint.load(run_dir)
    solid = overrides.pop("solid", None)
    mod = scenes.get(ck.scene)
    by_name = {p.name: p for p in mod.PARAMS}
    t_end = None
    if "t_end" in overrides:
        t_end = by_name["t_end"].validate(overrides["t_end"])
    checkpoint.check_restart(ck, name, overrides, t_end)
    absent = sorted(k for k in overrides if k not in by_name)
    if absent:
        raise checkpoint.CheckpointError(
            f"scene {ck.scene!r} has no parameter {', '.join(repr(k) for k in absent)} "
            "(it has no fluid guards to change)"
        )
    guards = {k: by_name[k].validate(v) for k, v in overrides.items() if k != "t_end"}
    params = {k: val for k, val in ck.params.items() if k in by_name}
    user = str(params.get("solid", "")).startswith("user:")
    if user:
        if solid is None or isinstance(solid, str):
            raise checkpoint.CheckpointError(
                f"the run in '{ck.path.parent}' coupled a user's solid ({params['solid']}): "
                "pass the same solid object again, fsi.run(restart=..., solid=...)"
            )
        params.pop("solid")
    elif solid is not None:
        raise checkpoint.CheckpointError(
            f"the run in '{ck.path.parent}' used the scene's own solid ({params.get('solid')}); "
            "a restart takes no solid object"
        )
    if t_end is not None:
        params["t_end"] = t_end
    params.update(guards)
    try:
        kw = dict(params, **({"solid": solid} if user else {}))
        scene = _build_scene(ck.scene, kw, precompile=_precompile)
    except ParameterError as exc:
        raise checkpoint.CheckpointError(
            f"the scene {ck.scene!r} cannot be built from the parameters of {ck.path}: {exc}"
        ) from None
    return scene, ck


def run(
    name: str | None = None,
    out=None,
    progress: bool | None = None,
    *,
    restart=None,
    checkpoint_interval: float | None = None,
    stop_at: float | None = None,
    **overrides: Any,
) -> runner.RunResult:
    """Build scene ``name`` with ``overrides`` and run it; outputs go to ``out`` if given.

    Args:
        name: scene name (with ``restart``: optional, must be the checkpoint's).
        out: output folder (with ``restart``: the restart folder, or None).
        progress: progress bar/lines (None: a bar on a terminal).
        restart: a run folder with a ``checkpoint.h5``: rebuild its scene from the stored
            parameters (``overrides`` may give only ``t_end``), continue it in that folder
            to t_end (:func:`restart_scene`).
        checkpoint_interval: simulated time between checkpoints, s (0 / None: only at a
            clean stop; a restart keeps the checkpoint's interval unless given).
        stop_at: stop with a checkpoint after the first step at or past this time, s.

    Example, a user's solid in a coupled scene::

        fsi.run("dam-break-column", solid=MySpringColumn(...), t_end=0.5)
    """
    if restart is not None:
        scene, ck = restart_scene(restart, name, _precompile=True, **overrides)
        run_dir = pathlib.Path(restart)
        if out is not None and pathlib.Path(out).resolve() != run_dir.resolve():
            raise checkpoint.CheckpointError(
                f"a restart continues in its own folder '{run_dir}', not in '{out}'"
            )
        return runner.run(
            scene, run_dir, progress=progress, checkpoint_interval=checkpoint_interval,
            stop_at=stop_at, restart=ck,
        )  # fmt: skip
    if name is None:
        raise ParameterError("fsi.run needs a scene name (or restart=DIR)")
    scene = _build_scene(name, overrides, precompile=True)
    return runner.run(
        scene, out, progress=progress, checkpoint_interval=checkpoint_interval, stop_at=stop_at
    )
