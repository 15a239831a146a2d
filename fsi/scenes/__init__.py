"""Scene registry: name -> module with PARAMS and build(values). Modules import lazily, so a
scene without an elastic solid never imports DOLFINx."""

from __future__ import annotations

import importlib

SCENES = {
    "hydrostatic-tank": "fsi.scenes.hydrostatic_tank",
    "dam-break": "fsi.scenes.dam_break",
    "plate-pressure": "fsi.scenes.plate_pressure",
    "hydrostatic-plate": "fsi.scenes.hydrostatic_plate",
    "dam-break-column": "fsi.scenes.dam_break_column",
    "moving-column": "fsi.scenes.moving_column",
}

DEFAULT_SCENE = "dam-break"


def get(name: str):
    """The scene module of ``name``; ValueError listing the known scenes otherwise."""
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; known scenes: {', '.join(SCENES)}")
    return importlib.import_module(SCENES[name])


def available() -> list[str]:
    """Scenes whose module is present in this installation."""
    out = []
    for name, mod in SCENES.items():
        if importlib.util.find_spec(mod) is not None:
            out.append(name)
    return out
