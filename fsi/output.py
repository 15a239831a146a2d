"""Output layer: history CSV, particle XDMF/HDF5 series, summary JSON, plots, progress, log.

Everything here works on plain numpy arrays and Python numbers; it knows nothing about the
solvers. Files are written so that a run that dies keeps what it wrote: the history is flushed
after every row, the particle HDF5 file is closed (hence flushed) after every frame and its XDMF
index is rewritten atomically, and JSON files are replaced atomically.

All writers are meant to be used on one process (MPI rank 0) only.

Files written in a run's output directory:

* ``history.csv``: header line with the column names, one row per sample (:class:`HistoryWriter`).
* ``particles.xdmf`` + ``particles.h5``: a temporal collection of point clouds that ParaView
  opens with its XDMF readers (:class:`ParticleWriter`).
* ``summary.json``: parameters and key results (:func:`write_summary`).
* ``*.png``: history plots (:func:`plot_history`).
* ``run.log``: timestamped diagnostic lines (:class:`RunLog`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import enum
import json
import math
import os
import pathlib
import re
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import IO, Any
from xml.sax.saxutils import quoteattr

import numpy as np

PathLike = str | os.PathLike

__all__ = [
    "HistoryWriter",
    "ParticleWriter",
    "Progress",
    "RunLog",
    "axis_label",
    "plot_history",
    "read_history",
    "to_jsonable",
    "truncate_history",
    "write_summary",
]


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _file_in(path: PathLike, default_name: str) -> pathlib.Path:
    """``path`` itself, or ``path / default_name`` when ``path`` is an existing directory."""
    p = pathlib.Path(path)
    if p.is_dir():
        p = p / default_name
    return p


def _atomic_write_text(path: pathlib.Path, text: str, fsync: bool = False) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder + os.replace.

    A reader sees either the old or the new complete file, never a partial one.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _format_number(v: Any, float_format: str | None) -> str:
    """One CSV cell: ints as ints, floats repr-exact (or ``float_format % v``)."""
    if type(v) is float:  # the recorder's rows: the same cell as below, without the checks
        return repr(v) if float_format is None or not math.isfinite(v) else float_format % v
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    x = float(v)
    if float_format is None or not math.isfinite(x):
        return repr(x)  # 'nan', 'inf', '-inf' for non-finite values
    return float_format % x


# --------------------------------------------------------------------------------------------
# history.csv
# --------------------------------------------------------------------------------------------


class HistoryWriter:
    """Writes ``history.csv``: a header line, then one row per :meth:`write`, flushed at once.

    Numbers are written repr-exact by default (``float`` round-trips bit for bit); integers
    (e.g. the step count) as integers; NaN/inf as ``nan``, ``inf``, ``-inf``. Every row is
    flushed to the operating system right after it is written, so a crashed run keeps all the
    rows written before the crash (no fsync per row).

    Example:
        >>> with HistoryWriter(out_dir, ["t", "step", "tip_disp_m"]) as h:  # doctest: +SKIP
        ...     h.write([0.0, 0, 0.0])

    Args:
        path: the CSV file, or an existing directory (then ``path / "history.csv"``).
        columns: column names (no commas, quotes or line breaks), e.g. ``["t", "step", ...]``.
            Units go in name suffixes (``_m``, ``_Pa``, ``_N``; see :func:`axis_label`).
        float_format: None for repr-exact floats, or a %-format such as ``"%.10g"``.
        append: add rows to an existing file with this header (a restarted run, after
            :func:`truncate_history`) instead of starting it afresh.

    Raises:
        ValueError: bad column names, or (append) a file whose header has other columns.
    """

    def __init__(
        self,
        path: PathLike,
        columns: Sequence[str],
        float_format: str | None = None,
        append: bool = False,
    ) -> None:
        columns = [str(c) for c in columns]
        if not columns:
            raise ValueError("HistoryWriter needs at least one column")
        for c in columns:
            if not c or any(ch in c for ch in ',"\n\r'):
                raise ValueError(f"bad history column name {c!r}")
        if len(set(columns)) != len(columns):
            raise ValueError(f"duplicate history column names in {columns}")
        self.path = _file_in(path, "history.csv")
        self.columns = columns
        self.float_format = float_format
        self.rows_written = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if append and self.path.exists():
            lines = self.path.read_text(encoding="utf-8").split("\n")
            if lines[0].strip().split(",") != columns:
                raise ValueError(
                    f"{self.path} has the columns {lines[0].strip()!r}, not {','.join(columns)!r}"
                )
            self.rows_written = sum(1 for line in lines[1:] if line.strip())
            self._file: IO[str] | None = open(self.path, "a", encoding="utf-8", newline="\n")  # noqa: SIM115
            return
        self._file = open(self.path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
        self._file.write(",".join(columns) + "\n")
        self._file.flush()

    def write(self, values: Sequence[float] | Mapping[str, float]) -> None:
        """Append one row and flush it.

        Args:
            values: one number per column, in column order, or a mapping column -> number
                (every column must be present).

        Raises:
            ValueError: wrong number of values, or a mapping that lacks a column.
            RuntimeError: the writer is closed.
        """
        if self._file is None:
            raise RuntimeError(f"HistoryWriter for {self.path} is closed")
        if isinstance(values, Mapping):
            missing = [c for c in self.columns if c not in values]
            if missing:
                raise ValueError(f"history row lacks columns {missing}")
            values = [values[c] for c in self.columns]
        if len(values) != len(self.columns):
            raise ValueError(
                f"history row has {len(values)} values for {len(self.columns)} columns "
                f"{self.columns}"
            )
        ff = self.float_format
        self._file.write(",".join(_format_number(v, ff) for v in values) + "\n")
        self._file.flush()
        self.rows_written += 1

    def close(self) -> None:
        """Flush, fsync and close the file (idempotent)."""
        if self._file is not None:
            self._file.flush()
            with contextlib.suppress(OSError):
                os.fsync(self._file.fileno())
            self._file.close()
            self._file = None

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._file is None

    def __enter__(self) -> HistoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()


def _parse_column(cells: list[str]) -> np.ndarray:
    """int64 when every cell is an integer literal, float64 otherwise."""
    try:
        return np.array([int(c) for c in cells], dtype=np.int64)
    except ValueError:
        return np.array([float(c) for c in cells], dtype=np.float64)


def read_history(path: PathLike) -> dict[str, np.ndarray]:
    """Read a ``history.csv`` written by :class:`HistoryWriter`.

    A last line cut short by a crash (no line break at its end, or too few cells) is ignored.

    Args:
        path: the CSV file, or a directory holding ``history.csv``.

    Returns:
        Column name -> array (n_rows,), in file order. Columns whose cells are all integers
        (e.g. ``step``) are int64, the others float64 (``nan``/``inf`` allowed).
    """
    p = _file_in(path, "history.csv")
    text = p.read_text(encoding="utf-8")
    lines = text.split("\n")
    # Without a final line break the last line may be incomplete: drop it.
    complete = lines[:-1]
    if not complete:
        raise ValueError(f"{p}: no header line")
    columns = complete[0].strip().split(",")
    ncol = len(columns)
    rows = []
    for line in complete[1:]:
        line = line.strip()
        if not line:
            continue
        cells = line.split(",")
        if len(cells) != ncol:
            continue  # damaged row
        rows.append(cells)
    if not rows:
        return {c: np.zeros(0, dtype=np.float64) for c in columns}
    return {c: _parse_column([r[j] for r in rows]) for j, c in enumerate(columns)}


def truncate_history(
    path: PathLike,
    n_rows: int,
    columns: Sequence[str],
    expect_last: Sequence[float] | None = None,
) -> list[list[float]]:
    """Keep the header and the first ``n_rows`` rows of a ``history.csv`` (a restart).

    The kept lines are copied byte for byte; the file is replaced atomically, after every
    check has passed (nothing is written otherwise).

    Args:
        path: the CSV file, or a directory holding ``history.csv``.
        n_rows: rows to keep (those written up to a checkpoint).
        columns: the header the file must have.
        expect_last: the first values of the last kept row (e.g. its t and step), which
            must match exactly.

    Returns:
        The kept rows, each a list of floats (the step count too), in file order.

    Raises:
        ValueError: the file has another header, fewer than ``n_rows`` complete rows or
            another last row than ``expect_last``.
        FileNotFoundError: no such file.
    """
    p = _file_in(path, "history.csv")
    lines = p.read_text(encoding="utf-8").split("\n")
    columns = [str(c) for c in columns]
    if not lines or lines[0].strip().split(",") != columns:
        raise ValueError(
            f"{p} has the columns {lines[0].strip()!r}, the scene {','.join(columns)!r}"
        )
    body = [line for line in lines[1:-1] if line.strip()]  # complete lines only
    if len(body) < n_rows:
        raise ValueError(f"{p} has {len(body)} complete rows, fewer than the {n_rows} expected")
    kept = body[:n_rows]
    rows = []
    for line in kept:
        cells = line.strip().split(",")
        if len(cells) != len(columns):
            raise ValueError(f"{p}: a damaged row among the first {n_rows}: {line!r}")
        rows.append([float(c) for c in cells])
    if expect_last is not None and n_rows > 0:
        want = [float(v) for v in expect_last]
        got = rows[-1][: len(want)]
        if got != want:
            raise ValueError(f"row {n_rows} starts with {got}, expected {want}")
    _atomic_write_text(p, "\n".join([lines[0], *kept]) + "\n", fsync=True)
    return rows


# --------------------------------------------------------------------------------------------
# particles.xdmf + particles.h5
# --------------------------------------------------------------------------------------------

# numpy kind/itemsize -> (XDMF DataType, Precision)
_XDMF_TYPES = {
    ("f", 8): ("Float", "8"),
    ("f", 4): ("Float", "4"),
    ("i", 8): ("Int", "8"),
    ("i", 4): ("Int", "4"),
    ("i", 2): ("Int", "2"),
    ("i", 1): ("Int", "1"),
    ("u", 8): ("UInt", "8"),
    ("u", 4): ("UInt", "4"),
    ("u", 2): ("UInt", "2"),
    ("u", 1): ("UInt", "1"),
}


def _xdmf_dtype(a: np.ndarray) -> tuple[np.ndarray, str, str]:
    """Array converted to an XDMF-expressible dtype, with its DataType and Precision."""
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    key = (a.dtype.kind, a.dtype.itemsize)
    if key not in _XDMF_TYPES:
        a = a.astype(np.float64)
        key = ("f", 8)
    dt, prec = _XDMF_TYPES[key]
    return a, dt, prec


def _pad_columns(a: np.ndarray, ncols: int) -> np.ndarray:
    """(N, k) -> (N, ncols) with zero columns appended."""
    out = np.zeros((a.shape[0], ncols), dtype=a.dtype)
    out[:, : a.shape[1]] = a
    return out


_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+\-]*")


def _check_name(name: str, what: str) -> None:
    """Names go into HDF5 paths and XDMF text: letters, digits, ``_ . + -`` only."""
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise ValueError(f"bad {what} name {name!r} (use letters, digits, _ . + -)")


class ParticleWriter:
    """Time series of particle clouds: one XDMF file (temporal collection) + one HDF5 file.

    Each :meth:`write` adds one frame: a Polyvertex grid with N points (N may change between
    frames), geometry ``XYZ`` (2D positions are padded with z = 0, which every ParaView reader
    handles), and node-centred attributes. 2D vectors (N, 2) are padded to (N, 3) with a zero z
    component and 2D tensors (N, 2, 2) to (N, 3, 3), since ParaView expects 3 components.

    HDF5 layout (``<name>.h5``)::

        /Step<k>/points              (N, 3) float64, m
        /Step<k>/fields/<field>      (N,) | (N, 3) | (N, 9) | (N, m)
        /connectivity/N<n>           (n, 1) int32 = 0..n-1, shared by frames with n points

    Robustness: the HDF5 file is opened, written and closed for every frame (closing flushes
    it and releases HDF5's file lock, so ParaView can open the files while the run goes on),
    and the XDMF index is rewritten through a temporary file + ``os.replace`` after every frame.
    If the run dies, both files describe every completed frame.

    Args:
        out_dir: output directory (created if missing).
        name: base name of the files (``<name>.xdmf``, ``<name>.h5``).
        dim: spatial dimension, 2 or 3; None: taken from the first frame's positions.
        compression: h5py compression for the datasets (None, or e.g. ``"gzip"``).
        keep_frames: None (default) starts the files afresh; a number k continues an
            existing series (a restarted run): its first k frames are kept, later ones
            dropped, and the next :meth:`write` adds frame k.

    Raises:
        ValueError: (keep_frames) the HDF5 file is missing or holds fewer than k frames.
    """

    def __init__(
        self,
        out_dir: PathLike,
        name: str = "particles",
        dim: int | None = None,
        compression: str | None = None,
        keep_frames: int | None = None,
    ) -> None:
        _check_name(name, "file")
        if dim is not None and dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        self.out_dir = pathlib.Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.dim = dim
        self.compression = compression
        self.xdmf_path = self.out_dir / f"{name}.xdmf"
        self.h5_path = self.out_dir / f"{name}.h5"
        self.n_frames = 0
        self.times: list[float] = []
        self._grids: list[str] = []  # XML text of each frame's grid
        self._closed = False
        import h5py

        self._h5py = h5py
        if keep_frames is not None:
            self._resume(int(keep_frames))
            return
        # Start a fresh HDF5 file (an older one from a previous run in the same folder goes).
        with h5py.File(self.h5_path, "w") as f:
            f.attrs["creator"] = "fsi.output.ParticleWriter"
        with contextlib.suppress(FileNotFoundError):
            self.xdmf_path.unlink()

    def _resume(self, k: int) -> None:
        """Keep frames 0..k-1 of the existing files, drop the later ones, rebuild the index."""
        if not self.h5_path.exists():
            if k == 0:
                with self._h5py.File(self.h5_path, "w") as f:
                    f.attrs["creator"] = "fsi.output.ParticleWriter"
                return
            raise ValueError(f"{self.h5_path} is missing: cannot continue its {k} frames")
        with self._h5py.File(self.h5_path, "a") as f:
            for j in range(k):
                if f"Step{j}" not in f:
                    raise ValueError(f"{self.h5_path} holds fewer than the {k} frames expected")
            for key in [g for g in f if g.startswith("Step") and int(g[4:]) >= k]:
                del f[key]
            for j in range(k):
                g = f[f"Step{j}"]
                n = int(g["points"].shape[0])
                meta = []
                order = str(g.attrs.get("field_order", "")) or ",".join(g["fields"])
                for fname in order.split(",") if order else []:
                    ds = g["fields"][fname]
                    kind = ds.attrs.get("kind")
                    if kind is None:  # a file from before the kind was stored
                        shp = ds.shape
                        kind = (
                            "Scalar"
                            if len(shp) == 1
                            else {3: "Vector", 9: "Tensor"}.get(shp[1], "Matrix")
                        )
                    dt, prec = _XDMF_TYPES[(ds.dtype.kind, ds.dtype.itemsize)]
                    meta.append((fname, str(kind), ds.shape, dt, prec))
                t = float(g.attrs["time"])
                self._grids.append(self._grid_xml(j, t, n, meta))
                self.times.append(t)
        self.n_frames = k
        self._write_xdmf()

    # -- writing ------------------------------------------------------------------------------

    def write(
        self, t: float, x: np.ndarray, fields: Mapping[str, np.ndarray] | None = None
    ) -> None:
        """Add one frame.

        Args:
            t: time of the frame, s.
            x: particle positions (N, dim), m.
            fields: name -> per-particle values: (N,) scalar, (N, dim) vector,
                (N, dim, dim) tensor, or (N, m) for any other m (written as a Matrix
                attribute). Floats, ints and bools are kept (bools as uint8); other dtypes
                become float64.

        Raises:
            ValueError: shapes that do not match N or dim, or bad field names.
            RuntimeError: the writer is closed.
        """
        if self._closed:
            raise RuntimeError(f"ParticleWriter for {self.xdmf_path} is closed")
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] not in (2, 3):
            raise ValueError(f"positions must have shape (N, 2) or (N, 3), got {x.shape}")
        if self.dim is None:
            self.dim = int(x.shape[1])
        if x.shape[1] != self.dim:
            raise ValueError(f"positions have shape {x.shape}, expected (N, {self.dim})")
        n = int(x.shape[0])
        dim = self.dim
        prepared = []
        for fname, values in (fields or {}).items():
            _check_name(fname, "field")
            a = np.asarray(values)
            if a.shape[:1] != (n,):
                raise ValueError(f"field {fname!r} has shape {a.shape}, expected ({n}, ...)")
            if a.ndim == 1:
                kind = "Scalar"
            elif a.ndim == 2 and a.shape[1] == dim:
                kind = "Vector"
                if dim == 2:
                    a = _pad_columns(a, 3)
            elif a.ndim == 3 and a.shape[1:] == (dim, dim):
                kind = "Tensor"
                if dim == 2:
                    pad = np.zeros((n, 3, 3), dtype=a.dtype)
                    pad[:, :2, :2] = a
                    a = pad
                a = a.reshape(n, 9)
            elif a.ndim == 2:
                kind = "Matrix"
            else:
                raise ValueError(
                    f"field {fname!r} has shape {a.shape}; use (N,), (N, {dim}), "
                    f"(N, {dim}, {dim}) or (N, m)"
                )
            a, dt, prec = _xdmf_dtype(np.ascontiguousarray(a))
            prepared.append((fname, kind, a, dt, prec))

        k = self.n_frames
        step = f"Step{k}"
        pts = x if dim == 3 else _pad_columns(x, 3)
        with self._h5py.File(self.h5_path, "a") as f:
            if step in f:  # left over from a frame that failed half-way
                del f[step]
            g = f.create_group(step)
            g.attrs["time"] = float(t)
            g.create_dataset("points", data=pts, compression=self.compression)
            fg = g.create_group("fields")
            g.attrs["field_order"] = ",".join(fname for fname, *_ in prepared)
            for fname, kind, a, _dt, _prec in prepared:
                ds = fg.create_dataset(fname, data=a, compression=self.compression)
                ds.attrs["kind"] = kind  # the XDMF attribute type, for a restart's index
            cg = f.require_group("connectivity")
            if f"N{n}" not in cg:
                cg.create_dataset(f"N{n}", data=np.arange(n, dtype=np.int32).reshape(-1, 1))

        tt = float(t)
        meta = [(fname, kind, a.shape, dt, prec) for fname, kind, a, dt, prec in prepared]
        self._grids.append(self._grid_xml(k, tt, n, meta))
        self.times.append(tt)
        self.n_frames += 1
        self._write_xdmf()

    def _grid_xml(self, k: int, tt: float, n: int, meta) -> str:
        """The XDMF text of frame k at time tt with n points; meta: (name, kind, shape,
        DataType, Precision) per field."""
        step = f"Step{k}"
        h5name = self.h5_path.name
        lines = [
            f'      <Grid Name="{self.name}_{k}" GridType="Uniform">',
            f'        <Time Value="{tt!r}"/>',
            f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
            'NodesPerElement="1">',
            f'          <DataItem Dimensions="{n} 1" NumberType="Int" Precision="4" '
            f'Format="HDF">{h5name}:/connectivity/N{n}</DataItem>',
            "        </Topology>",
            '        <Geometry GeometryType="XYZ">',
            f'          <DataItem Dimensions="{n} 3" NumberType="Float" Precision="8" '
            f'Format="HDF">{h5name}:/{step}/points</DataItem>',
            "        </Geometry>",
        ]
        for fname, kind, shape, dt, prec in meta:
            dims = " ".join(str(d) for d in shape)
            lines += [
                f'        <Attribute Name={quoteattr(fname)} AttributeType="{kind}" Center="Node">',
                f'          <DataItem Dimensions="{dims}" NumberType="{dt}" '
                f'Precision="{prec}" Format="HDF">{h5name}:/{step}/fields/{fname}</DataItem>',
                "        </Attribute>",
            ]
        lines.append("      </Grid>")
        return "\n".join(lines)

    def _write_xdmf(self) -> None:
        head = (
            '<?xml version="1.0"?>\n'
            '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
            '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">\n'
            "  <Domain>\n"
            f'    <Grid Name="{self.name}" GridType="Collection" CollectionType="Temporal">\n'
        )
        tail = "\n    </Grid>\n  </Domain>\n</Xdmf>\n"
        _atomic_write_text(self.xdmf_path, head + "\n".join(self._grids) + tail)

    def close(self) -> None:
        """Finish the series (idempotent). The files are complete after every frame anyway."""
        self._closed = True

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    def __enter__(self) -> ParticleWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# summary.json
# --------------------------------------------------------------------------------------------


def _float_json(x: float) -> float | str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types, recursively.

    numpy scalars -> int/float/bool, numpy arrays -> (nested) lists, tuples/sets -> lists,
    NaN/inf -> ``"nan"``, ``"inf"``, ``"-inf"``, dict keys -> str, paths and bytes -> str,
    dataclasses -> dicts, enums -> their values, complex -> ``[re, im]``, anything else -> str.
    """
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (bytes, bytearray)):
        return obj.decode("utf-8", errors="replace")
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float_json(float(obj))
    if isinstance(obj, (complex, np.complexfloating)):
        return [_float_json(obj.real), _float_json(obj.imag)]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        items = [to_jsonable(v) for v in obj]
        with contextlib.suppress(TypeError):
            items.sort()
        return items
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (datetime.datetime, datetime.date)):
        return obj.isoformat()
    if isinstance(obj, Iterable):
        return [to_jsonable(v) for v in obj]
    return str(obj)


def write_summary(path: PathLike, summary: Mapping[str, Any]) -> pathlib.Path:
    """Write ``summary.json`` atomically (temporary file + fsync + os.replace).

    Args:
        path: the JSON file, or an existing directory (then ``path / "summary.json"``).
        summary: any nesting of dicts/lists with numbers, strings, numpy scalars and arrays;
            converted by :func:`to_jsonable` (NaN/inf become the strings "nan"/"inf"/"-inf").

    Returns:
        The path written.
    """
    p = _file_in(path, "summary.json")
    text = json.dumps(to_jsonable(dict(summary)), indent=2, allow_nan=False) + "\n"
    _atomic_write_text(p, text, fsync=True)
    return p


# --------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------

# Column-name suffix -> unit, longest suffixes first (matched on whole "_"-separated tokens).
_UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_kg_m3", "kg/m³"),
    ("_m3_s", "m³/s"),
    ("_m2_s", "m²/s"),
    ("_m_s2", "m/s²"),
    ("_rad_s", "rad/s"),
    ("_N_m", "N/m"),
    ("_m_s", "m/s"),
    ("_Nm", "N·m"),
    ("_MPa", "MPa"),
    ("_kPa", "kPa"),
    ("_GPa", "GPa"),
    ("_Pa", "Pa"),
    ("_kN", "kN"),
    ("_mm", "mm"),
    ("_m2", "m²"),
    ("_m3", "m³"),
    ("_kg", "kg"),
    ("_rad", "rad"),
    ("_deg", "°"),
    ("_Hz", "Hz"),
    ("_kJ", "kJ"),
    ("_J", "J"),
    ("_W", "W"),
    ("_N", "N"),
    ("_m", "m"),
    ("_s", "s"),
)


def axis_label(column: str) -> str:
    """Axis label from a column name with a unit suffix.

    Examples: ``"tip_disp_x_m"`` -> ``"tip disp x [m]"``, ``"p_gauge_Pa"`` -> ``"p gauge [Pa]"``,
    ``"fx_N"`` -> ``"fx [N]"``, ``"u_m_s"`` -> ``"u [m/s]"``; a name without a known suffix
    is returned with underscores turned into spaces.
    """
    for suffix, unit in _UNIT_SUFFIXES:
        if column.endswith(suffix) and len(column) > len(suffix):
            return f"{column[: -len(suffix)].replace('_', ' ')} [{unit}]"
    return column.replace("_", " ")


def plot_history(
    history: Mapping[str, np.ndarray],
    columns: Sequence[str] | None,
    references: Sequence[Any] = (),
    path_png: PathLike = "history.png",
    title: str = "",
    time_column: str = "t",
) -> pathlib.Path:
    """Plot history columns against time, one subplot per column, and save a PNG.

    Uses matplotlib's object API with the Agg canvas (no pyplot, no display, no global backend
    change).

    Args:
        history: column name -> array (n,), e.g. from :func:`read_history`; must hold
            ``time_column`` (s).
        columns: columns to plot, one subplot each (shared time axis); None or empty: every
            column except time and ``step``. A column absent from ``history`` gets an empty
            subplot that says so.
        references: objects with attributes ``column``, ``label``, ``values`` and ``t``
            (e.g. :class:`fsi.scene.Reference`): ``t`` None and ``values`` a scalar draws a
            horizontal line; ``values`` a str names another history column drawn as the
            reference curve; otherwise the curve (t, values). Drawn dashed on the subplot of
            their column; references to other columns are ignored.
        path_png: output file (parent folders are created).
        title: figure title.
        time_column: name of the time column.

    Returns:
        The path of the PNG written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not columns:
        columns = [c for c in history if c not in (time_column, "step")]
    columns = list(columns)
    n = max(len(columns), 1)
    fig = Figure(figsize=(8.0, 1.0 + 2.2 * n), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    t = np.asarray(history.get(time_column, np.zeros(0)), dtype=float)
    for ax, col in zip(axes, columns, strict=False):
        ax.set_ylabel(axis_label(col))
        ax.grid(True, alpha=0.3)
        if col in history and len(t) == len(history[col]):
            ax.plot(t, np.asarray(history[col], dtype=float), "-", lw=1.4, label="simulation")
        else:
            ax.text(
                0.5,
                0.5,
                f"no data for {col!r}",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
        has_ref = False
        for k, ref in enumerate(r for r in references if getattr(r, "column", None) == col):
            color = f"C{k + 1}"
            label = str(getattr(ref, "label", "reference"))
            rt = getattr(ref, "t", None)
            if isinstance(ref.values, str):  # another history column drawn as the reference
                if ref.values in history and len(t) == len(history[ref.values]):
                    ax.plot(t, np.asarray(history[ref.values], dtype=float), "--", lw=1.2,
                            color=color, label=label)  # fmt: skip
                    has_ref = True
            elif rt is None:
                v = float(np.asarray(ref.values, dtype=float).reshape(-1)[0])
                if math.isfinite(v):
                    ax.axhline(v, ls="--", lw=1.2, color=color, label=label)
                    has_ref = True
            else:
                ax.plot(
                    np.asarray(rt, dtype=float),
                    np.asarray(ref.values, dtype=float),
                    "--",
                    lw=1.2,
                    color=color,
                    label=label,
                )
                has_ref = True
        if has_ref:
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel(axis_label(f"{time_column}_s") if time_column == "t" else time_column)
    if title:
        fig.suptitle(title)
    p = pathlib.Path(path_png)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    return p


# --------------------------------------------------------------------------------------------
# progress
# --------------------------------------------------------------------------------------------


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}"


def _fmt_extra(extra: Mapping[str, Any] | None) -> str:
    if not extra:
        return ""
    parts = []
    for k, v in extra.items():
        if isinstance(v, (float, np.floating)):
            parts.append(f"{k}={float(v):.4g}")
        else:
            parts.append(f"{k}={v}")
    return " ".join(parts)


class Progress:
    """Progress of a run in simulated time, with ETA.

    On a terminal it shows a tqdm bar; otherwise (log file, CI) it prints a plain line to the
    stream at most every ``interval_s`` seconds, e.g.::

        [dam_break] t=0.1234/1 s (12.3%) wall 0:01:23 ETA 0:09:52 steps/s 812.4 step 6789 dt=1e-05

    ETA = wall time so far * (remaining simulated time) / (simulated time so far).

    :meth:`update` is meant to be called every time step and costs well under a microsecond
    almost always: it stores its arguments and returns, and only every k-th call (k adapted to
    the step rate so that the clock is read about every 0.1 s, at most twofold growth per
    read, k <= 1000) reads the clock.

    Args:
        total_time: end time of the simulation, s (> 0).
        enabled: None: auto (tqdm bar if ``stream`` is a TTY, plain lines otherwise);
            True: tqdm bar even without a TTY; False: no output at all.
        desc: short label (e.g. the scene name).
        interval_s: minimum wall time between plain lines, s.
        stream: where to write (default: ``sys.stderr``).
        t_start: simulated start time, s (for restarts).
    """

    _CHECK_PERIOD_S = 0.1  # target wall time between clock reads
    _BAR_PERIOD_S = 0.5  # target wall time between tqdm refreshes
    _MAX_EVERY = 1000  # at most this many calls between clock reads

    def __init__(
        self,
        total_time: float,
        enabled: bool | None = None,
        desc: str = "",
        interval_s: float = 30.0,
        stream: IO[str] | None = None,
        t_start: float = 0.0,
    ) -> None:
        self.total_time = float(total_time)
        self.desc = desc
        self.interval_s = float(interval_s)
        self.stream = stream if stream is not None else sys.stderr
        self.t_start = float(t_start)
        if enabled is None:
            try:
                tty = bool(self.stream.isatty())
            except (AttributeError, ValueError):
                tty = False
            self.mode = "bar" if tty else "lines"
        else:
            self.mode = "bar" if enabled else "off"
        self._t = self.t_start
        self._step = 0
        self._step0: int | None = None
        self._extra: Mapping[str, Any] | None = None
        self._calls = 0
        self._next_check = 1
        self._every = 1
        self._wall0 = time.monotonic()
        self._last_check_wall = self._wall0
        self._last_check_calls = 0
        self._last_emit = -math.inf
        self._bar: Any = None
        self._closed = False
        if self.mode == "bar":
            from tqdm import tqdm

            span = max(self.total_time - self.t_start, 0.0)
            self._bar = tqdm(
                total=span,
                desc=desc or None,
                file=self.stream,
                dynamic_ncols=True,
                leave=True,
                bar_format=("{desc}: " if desc else "")
                + "{percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]",
            )

    def update(self, t: float, step: int, extra: Mapping[str, Any] | None = None) -> None:
        """Report the state after a time step.

        Args:
            t: simulated time reached, s.
            step: step count.
            extra: optional values to show (e.g. ``{"dt": 1e-5}``); only formatted when a
                line or bar refresh is actually printed.
        """
        self._t = t
        self._step = step
        self._extra = extra
        self._calls += 1
        if self._calls < self._next_check or self.mode == "off":
            return
        self._check()

    def _check(self) -> None:
        now = time.monotonic()
        if self._step0 is None:  # first call: one step has been done since the start
            self._step0 = self._step - 1
        # adapt k so that the clock is read about every _CHECK_PERIOD_S
        dt_wall = now - self._last_check_wall
        dcalls = self._calls - self._last_check_calls
        if dt_wall > 0 and dcalls > 0:
            # grow k at most twofold per check (a fast first step must not make k huge),
            # shrink it at once when steps get slower
            want = dcalls / dt_wall * self._CHECK_PERIOD_S
            self._every = int(min(max(want, 1), 2 * self._every, self._MAX_EVERY))
        self._last_check_wall = now
        self._last_check_calls = self._calls
        self._next_check = self._calls + self._every
        if self.mode == "bar":
            if now - self._last_emit >= self._BAR_PERIOD_S:
                self._emit_bar(now)
        elif now - self._last_emit >= self.interval_s:
            self._emit_line(now)

    def _stats(self, now: float) -> tuple[float, float, float, float]:
        """(fraction done, wall elapsed s, ETA s, steps per wall second)."""
        span = self.total_time - self.t_start
        done = float(self._t) - self.t_start
        frac = done / span if span > 0 else 1.0
        wall = now - self._wall0
        eta = wall * (span - done) / done if done > 0 else math.inf
        steps = self._step - (self._step0 or 0)
        sps = steps / wall if wall > 0 else 0.0
        return frac, wall, max(eta, 0.0), sps

    def _emit_line(self, now: float, final: bool = False) -> None:
        self._last_emit = now
        frac, wall, eta, sps = self._stats(now)
        head = f"[{self.desc}] " if self.desc else ""
        extra = _fmt_extra(self._extra)
        line = (
            f"{head}t={float(self._t):.6g}/{self.total_time:.6g} s ({100 * frac:.1f}%) "
            f"wall {_hms(wall)} ETA {_hms(0.0 if final else eta)} steps/s {sps:.4g} "
            f"step {self._step}"
        )
        if extra:
            line += " " + extra
        if final:
            line += " done"
        with contextlib.suppress(OSError, ValueError):
            self.stream.write(line + "\n")
            self.stream.flush()

    def _emit_bar(self, now: float) -> None:
        self._last_emit = now
        bar = self._bar
        _, _, _, sps = self._stats(now)
        span = max(self.total_time - self.t_start, 0.0)
        done = min(max(float(self._t) - self.t_start, 0.0), span)
        post = f"t={float(self._t):.5g}/{self.total_time:.5g} s, {sps:.4g} steps/s"
        extra = _fmt_extra(self._extra)
        if extra:
            post += ", " + extra
        bar.set_postfix_str(post, refresh=False)
        bar.n = done
        bar.refresh()

    def close(self) -> None:
        """Print the final state (idempotent)."""
        if self._closed:
            return
        self._closed = True
        now = time.monotonic()
        if self._step0 is None:
            self._step0 = 0
        if self.mode == "lines":
            self._emit_line(now, final=True)
        elif self.mode == "bar":
            self._emit_bar(now)
            self._bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# run.log
# --------------------------------------------------------------------------------------------


class RunLog:
    """Appends timestamped lines to ``run.log``, flushed per line.

    Each line reads ``2025-01-31T12:00:00.123 +12.345s LEVEL message``: local wall-clock time,
    seconds since the log was opened, level, message (continuation lines of a multi-line
    message are indented).

    Args:
        path: the log file, or an existing directory (then ``path / "run.log"``).
        echo: also write each line to this stream (e.g. ``sys.stderr``), or None.
        mode: ``"a"`` to append (default) or ``"w"`` to start afresh.
    """

    def __init__(self, path: PathLike, echo: IO[str] | None = None, mode: str = "a") -> None:
        if mode not in ("a", "w"):
            raise ValueError(f"mode must be 'a' or 'w', got {mode!r}")
        self.path = _file_in(path, "run.log")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.echo = echo
        self._t0 = time.monotonic()
        self._file: IO[str] | None = open(self.path, mode, encoding="utf-8", newline="\n")  # noqa: SIM115

    def log(self, message: str, level: str = "INFO") -> None:
        """Write one entry and flush it.

        Args:
            message: text; line breaks inside it become indented continuation lines.
            level: short tag, e.g. "INFO", "WARN", "GUARD", "ERROR".
        """
        stamp = datetime.datetime.now().isoformat(timespec="milliseconds")
        rel = time.monotonic() - self._t0
        body = str(message).rstrip("\n").replace("\n", "\n    ")
        line = f"{stamp} +{rel:.3f}s {level} {body}\n"
        if self._file is not None:
            self._file.write(line)
            self._file.flush()
        if self.echo is not None:
            with contextlib.suppress(OSError, ValueError):
                self.echo.write(line)
                self.echo.flush()

    def info(self, message: str) -> None:
        """``log(message, "INFO")``."""
        self.log(message, "INFO")

    def warning(self, message: str) -> None:
        """``log(message, "WARN")``."""
        self.log(message, "WARN")

    def error(self, message: str) -> None:
        """``log(message, "ERROR")``."""
        self.log(message, "ERROR")

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
