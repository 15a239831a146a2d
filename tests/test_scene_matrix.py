"""Every registered scene runs end to end, short and coarse, with each kernel and each EOS.

``TINY`` (below) holds, per scene, the overrides that make a run take a few seconds: a coarse
spacing, a small box, a few dozen steps. A scene in ``fsi.scenes.available()`` without an
entry runs with ``DEFAULT_TINY``; extend the table when adding a scene. Scenes with a fluid
run with the quartic and the Wendland kernel (default EOS) and with each EOS (default
kernel); every run must complete with finite results and every particle's density within the
guard's range (a completed run passes the guard every step, so this is checked again on the
final state), and a fluid that has moved must have finite, bounded speeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fsi
from fsi import scenes
from fsi.output import axis_label
from fsi.runner import run

#: scene -> overrides for a tiny run (seconds). Extend this table for new scenes.
TINY: dict[str, dict] = {
    "dam-break": dict(dp=0.04, t_end=0.02, field_interval=0.0),
    "hydrostatic-tank": dict(
        dp=0.05,
        t_end=0.02,
        water_depth=0.3,
        tank_width=0.3,
        tank_height=0.4,
        probe_height=0.05,
        field_interval=0.0,
    ),  # fmt: skip
    "plate-pressure": dict(
        t_end=2e-4, element_size_x=0.05, element_size_y=0.025, field_interval=0.0
    ),  # fmt: skip
    "hydrostatic-plate": dict(dp=0.05, t_end=0.005, water_depth=0.3, field_interval=0.0),
    "dam-break-column": dict(dp=0.03, t_end=0.005, field_interval=0.0, snapshot_times="none"),
    "moving-column": dict(
        dp=0.025,
        t_end=0.005,
        tank_length=0.6,
        tank_width=0.2,
        tank_height=0.2,
        column_height=0.3,
        field_interval=0.0,
        snapshot_times="none",
    ),  # fmt: skip
}
DEFAULT_TINY = dict(t_end=0.005, field_interval=0.0)

#: results a tiny run leaves NaN by design: comparisons with measurements at times the run
#: does not reach (e.g. the measured velocity record starts later than t_end)
NAN_OK: dict[str, set[str]] = {
    # a run of a few steps completes no region of Table 5 (NaN by design: its flat errors
    # stand for whole regions; rms_error_record_N is its figure)
    "dam-break-column": {
        "velocity_rms_error_m_s",
        "rms_error_I_N",
        "rms_error_II_N",
        "rms_error_III_N",
        "rms_error_I_II_N",
        "rms_error_I_II_III_N",
    },
}

KERNELS = ("quartic", "wendland")
EOS = ("gruneisen", "tait", "linear")
#: scenes that may be listed in the registry by the lead while their module is being written
OPTIONAL = ("dam-break-column", "moving-column")


def _registry_has(name: str) -> bool:
    return name in scenes.available()


def _has_fluid(name: str) -> bool:
    return any(p.name == "kernel" for p in fsi.parameters(name))


#: 3D scenes with an elastic column (~3 s a tiny run): one variant (Tait) in the default
#: suite, the other four marked slow
SLOW = ("dam-break-column", "moving-column")


def _cases():
    out = []
    for name in dict.fromkeys(list(scenes.SCENES) + list(OPTIONAL)):
        marks = [pytest.mark.slow] if name in SLOW else []
        if not _registry_has(name):  # listed but its module not there (yet): skipped below
            out.append(pytest.param(name, {}, id=name, marks=marks))
            continue
        if not _has_fluid(name):
            out.append(pytest.param(name, {}, id=name, marks=marks))
            continue
        for k in KERNELS:
            out.append(pytest.param(name, {"kernel": k}, id=f"{name}-{k}", marks=marks))
        for e in EOS:
            m = [] if e == "tait" else marks
            out.append(pytest.param(name, {"eos": e}, id=f"{name}-{e}", marks=m))
    return out


@pytest.mark.parametrize("name, variant", _cases())
def test_scene_runs_end_to_end(name, variant, tmp_path):
    if not _registry_has(name):
        pytest.skip(f"scene {name!r} is not in this installation's registry")
    overrides = TINY.get(name, DEFAULT_TINY) | variant
    scene = fsi.build_scene(name, **overrides)
    res = run(scene, out_dir=tmp_path, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    assert res.summary["status"] == "completed"
    # every numerical result is finite (lists element-wise)
    for key, val in res.results.items():
        vals = np.atleast_1d(np.asarray(val, dtype=object))
        for v in vals:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                assert math.isfinite(v) or key in NAN_OK.get(name, set()), (key, val)
    for col, arr in res.history.items():
        assert np.all(np.isfinite(np.asarray(arr, dtype=float))), col
    # every panel of history.png names its unit (the column's SI suffix, fsi.output.axis_label)
    for col in scene.plot_columns:
        assert col in res.history and axis_label(col).endswith("]"), (col, axis_label(col))
    fluid = scene.fluid
    if fluid is not None:
        s = fluid.state
        lo, hi = fluid.cfg.density_range
        rho0 = fluid.cfg.eos.rho0
        # the guard's own range, on the final state
        assert np.all((s.rho >= lo * rho0) & (s.rho <= hi * rho0)), (s.rho.min(), s.rho.max())
        assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.v))
        fl = s.kind == 0
        # a tiny run from rest: no particle faster than the sound speed (a weakly compressible
        # flow stays far below it; reaching c would mean the scheme blew up)
        speed = np.sqrt((s.v[fl] ** 2).sum(axis=1))
        assert speed.max() < float(s.c[fl].max()), speed.max()
        assert res.summary["fluid_steps"] >= 2
