"""The pairwise value grid: container, file format, and trilinear lookup of ``V`` and its gradient.

The grid holds the converged Hamilton-Jacobi value ``V(x, y, psi)`` of an ordered pair of Dubins
cars in the first car's body frame (see :mod:`safeinit.reach.dynamics`), with ``V <= 0`` the unsafe set,
and the gradient ``(p1, p2, p3) = grad V`` precomputed on the same nodes. ``psi`` is periodic on
``[-pi, pi)``; a relative position off the grid is far away and means "no conflict" (``V = +inf``).
The avoidance turn that the gradient implies is :func:`safeinit.reach.pair_system.optimal_control`.
"""

import json
from collections import namedtuple
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core.extending import intrinsic

from safeinit.core.io import DataFileError, atomic_path, sha256_arrays
from safeinit.reach.pair_system import optimal_control_array

FORMAT_VERSION = 1
EDGE_TOLERANCE = 1e-9  # cells: round-off slack at the x/y edges in interpolate

AxesSpec = namedtuple("AxesSpec", ["x0", "y0", "psi0", "dx", "dy", "dpsi", "nx", "ny", "npsi"])
AxesSpec.__doc__ = """The grid's axes as nine floats for :func:`interpolate`: first nodes ``x0``,
``y0`` (m), ``psi0`` (rad), spacings ``dx``, ``dy`` (m), ``dpsi`` (rad) and node counts ``nx``,
``ny``, ``npsi`` (as floats, so that the record is one numba type). A tuple: it unpacks and
compares like ``(x0, y0, psi0, dx, dy, dpsi, nx, ny, npsi)``."""


@njit(cache=True, inline="always")
def locate_cell(axes_spec, x, y, psi):
    """The trilinear cell of one relative state: ``(inside, ix, iy, ip, ip1, tx, ty, tp)``, the
    lower node indices, the next ``psi`` node (periodic) and the fractions within the cell;
    ``inside`` False off the ``x``/``y`` extent (and for a NaN coordinate). Inlined into its
    callers by numba (``inline="always"``): called as a function, it made the simulator 17%
    slower at N = 6 (``python benchmarks/run.py simulate``) and set_net's online phase 25% slower."""
    x0, y0, psi0, dx, dy, dpsi, nxf, nyf, npsif = axes_spec
    nx = int(nxf)
    ny = int(nyf)
    npsi = int(npsif)
    fx = (x - x0) / dx
    fy = (y - y0) / dy
    # ``dx`` is ``x[1] - x[0]``, so the last node can map a few ulps past ``nx - 1``: accept
    # (and clamp) positions within ``EDGE_TOLERANCE`` cells of the edge, so the edge nodes are
    # on the grid.
    if not (fx >= -EDGE_TOLERANCE and fx <= nx - 1 + EDGE_TOLERANCE
            and fy >= -EDGE_TOLERANCE and fy <= ny - 1 + EDGE_TOLERANCE):
        return False, 0, 0, 0, 0, 0.0, 0.0, 0.0
    fx = min(max(fx, 0.0), nx - 1.0)
    fy = min(max(fy, 0.0), ny - 1.0)
    fp = (psi - psi0) / dpsi
    fp = fp - npsi * np.floor(fp / npsi)
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    ip = int(fp)
    if ip >= npsi:
        ip = npsi - 1
    ip1 = ip + 1
    if ip1 == npsi:
        ip1 = 0
    return True, ix, iy, ip, ip1, fx - ix, fy - iy, fp - ip


@njit(cache=True)
def interpolate(table, axes_spec, x, y, psi):
    """Trilinear interpolation of ``(V, p1, p2, p3)`` at one relative state.

    ``table`` is ``float64[nx, ny, npsi, 4]``; ``axes_spec`` an :class:`AxesSpec`
    ``(x0, y0, psi0, dx, dy, dpsi, nx, ny, npsi)``. Periodic in ``psi``. Off the ``x``/``y``
    extent the pair is far apart: returns ``(+inf, 0, 0, 0)``. A NaN coordinate also returns
    ``+inf`` (it fails the extent test): callers check their inputs once, outside the hot loop
    (``ValueGrid.lookup``, ``controller.team_controls``, the simulator's input checks).
    """
    inside, ix, iy, ip, ip1, tx, ty, tp = locate_cell(axes_spec, x, y, psi)
    if not inside:
        return np.inf, 0.0, 0.0, 0.0
    out0 = 0.0
    out1 = 0.0
    out2 = 0.0
    out3 = 0.0
    for cx in range(2):
        wx = tx if cx == 1 else 1.0 - tx
        for cy in range(2):
            wy = ty if cy == 1 else 1.0 - ty
            wxy = wx * wy
            for cp in range(2):
                w = wxy * (tp if cp == 1 else 1.0 - tp)
                kp = ip1 if cp == 1 else ip
                row = table[ix + cx, iy + cy, kp]
                out0 += w * row[0]
                out1 += w * row[1]
                out2 += w * row[2]
                out3 += w * row[3]
    return out0, out1, out2, out3


@njit(cache=True)
def interpolate_value(values, axes_spec, x, y, psi):
    """``V`` alone at one relative state, from ``values[nx, ny, npsi]`` (the grid's
    ``values``): the same bits as ``interpolate(table, ...)[0]`` with a quarter of the memory
    traffic (+inf off the grid)."""
    inside, ix, iy, ip, ip1, tx, ty, tp = locate_cell(axes_spec, x, y, psi)
    if not inside:
        return np.inf
    return value_in_cell(values, ix, iy, ip, ip1, tx, ty, tp)


@njit(cache=True, inline="always")
def value_in_cell(values, ix, iy, ip, ip1, tx, ty, tp):
    """The trilinear ``V`` in the cell that :func:`locate_cell` found (:func:`interpolate_value`
    after the cell; split so that a caller can locate many cells, :func:`prefetch_cell` them and
    only then read them)."""
    out = 0.0
    for cx in range(2):
        wx = tx if cx == 1 else 1.0 - tx
        for cy in range(2):
            wy = ty if cy == 1 else 1.0 - ty
            wxy = wx * wy
            for cp in range(2):
                w = wxy * (tp if cp == 1 else 1.0 - tp)
                out += w * values[ix + cx, iy + cy, ip1 if cp == 1 else ip]
    return out


@intrinsic
def _prefetch(typingctx, array, i, j, k):
    """Ask the CPU to fetch ``array[i, j, k]``'s cache line (LLVM's ``llvm.prefetch``: a read,
    high locality); no effect on any value. Indices must be in bounds (no wraparound)."""
    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        index = [context.cast(builder, v, t, types.intp)
                 for v, t in zip(args[1:], signature.args[1:])]
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, index,
                                           wraparound=False)
        byte_pointer, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        function = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [byte_pointer, i32, i32, i32]),
            "llvm.prefetch.p0")
        builder.call(function, [builder.bitcast(pointer, byte_pointer), ir.Constant(i32, 0),
                                ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(array, i, j, k), codegen


@njit(cache=True, inline="always")
def prefetch_cell(values, ix, iy, ip, ip1):
    """Prefetch the cache lines of a cell's eight corners of ``values[nx, ny, npsi]``.

    A pair's lookup misses the cache (consecutive steps move its relative state to new cells,
    81 KB apart in ``x``): locating a team's cells first and prefetching them all lets the misses
    overlap instead of each stalling its own lookup."""
    for cx in range(2):
        for cy in range(2):
            _prefetch(values, ix + cx, iy + cy, ip)
            _prefetch(values, ix + cx, iy + cy, ip1)


@njit(cache=True)
def _lookup_many(table, axes_spec, rel, out):
    for k in range(rel.shape[0]):
        v, p1, p2, p3 = interpolate(table, axes_spec, rel[k, 0], rel[k, 1], rel[k, 2])
        out[k, 0] = v
        out[k, 1] = p1
        out[k, 2] = p2
        out[k, 3] = p3


@dataclass
class ValueGrid:
    """Converged pairwise value function on a uniform 3-D grid.

    Attributes: ``x[nx]``, ``y[ny]`` (m, endpoints included), ``psi[npsi]`` (rad, ``psi[0] = -pi``,
    periodic, ``psi[-1] = pi - dpsi``), ``values[nx, ny, npsi]`` (m: ``V <= 0`` is unsafe),
    ``gradient[nx, ny, npsi, 3]`` and a ``metadata`` dict (parameters, scheme, residual, ...).
    """

    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    values: np.ndarray
    gradient: np.ndarray
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.x = np.ascontiguousarray(self.x, dtype=np.float64)
        self.y = np.ascontiguousarray(self.y, dtype=np.float64)
        self.psi = np.ascontiguousarray(self.psi, dtype=np.float64)
        self.values = np.ascontiguousarray(self.values, dtype=np.float64)
        self.gradient = np.ascontiguousarray(self.gradient, dtype=np.float64)
        shape = (self.x.size, self.y.size, self.psi.size)
        if self.values.shape != shape or self.gradient.shape != shape + (3,):
            raise ValueError(
                f"value grid shapes disagree: axes {shape}, values {self.values.shape}, "
                f"gradient {self.gradient.shape}"
            )
        self._table = None

    @property
    def shape(self):
        return self.values.shape

    @property
    def axes_spec(self):
        """The :class:`AxesSpec` ``(x0, y0, psi0, dx, dy, dpsi, nx, ny, npsi)``, for :func:`interpolate`."""
        nx, ny, npsi = self.shape
        return AxesSpec(
            float(self.x[0]), float(self.y[0]), float(self.psi[0]),
            float(self.x[1] - self.x[0]), float(self.y[1] - self.y[0]), 2.0 * np.pi / npsi,
            float(nx), float(ny), float(npsi),
        )

    @property
    def table(self):
        """C-contiguous ``float64[nx, ny, npsi, 4]`` of ``(V, p1, p2, p3)`` (built once)."""
        if self._table is None:
            table = np.empty(self.shape + (4,))
            table[..., 0] = self.values
            table[..., 1:] = self.gradient
            self._table = table
        return self._table

    def lookup(self, rel):
        """``V[...]`` and ``grad V[..., 3]`` at relative states ``rel[..., 3]`` (trilinear)."""
        rel = np.asarray(rel, dtype=np.float64)
        if rel.shape[-1:] != (3,):
            raise ValueError(f"relative states must have shape [..., 3], got {rel.shape}")
        if np.isnan(rel).any():
            # interpolate maps a NaN position to "off the grid", V = +inf ("no conflict"); the
            # check is here, at the API boundary, not per lookup in the numba kernel
            raise ValueError("relative states hold NaN: a NaN position would read as V = +inf "
                             "(no conflict)")
        flat = np.ascontiguousarray(rel.reshape(-1, 3))
        out = np.empty((flat.shape[0], 4))
        _lookup_many(self.table, self.axes_spec, flat, out)
        out = out.reshape(rel.shape[:-1] + (4,))
        return out[..., 0], out[..., 1:]

    def avoidance_turn(self, rel, max_turn_rate=1.0):
        """Optimal avoidance turn rate (rad/s) of car i against j at relative states ``rel``
        (:func:`~safeinit.reach.pair_system.optimal_control` of the interpolated gradient)."""
        rel = np.asarray(rel, dtype=np.float64)
        _, grad = self.lookup(rel)
        return optimal_control_array(rel, grad, max_turn_rate)

    def unsafe_fraction(self):
        """Share of grid nodes with ``V <= 0``."""
        return float(np.mean(self.values <= 0.0))


def save_value_grid(path, grid):
    """Write ``grid`` to ``path`` (``.npz``) atomically, with a checksum of its arrays."""
    arrays = {"x": grid.x, "y": grid.y, "psi": grid.psi, "values": grid.values,
              "gradient": grid.gradient}
    meta = dict(grid.metadata)
    meta["format_version"] = FORMAT_VERSION
    meta["checksum_sha256"] = sha256_arrays(arrays)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, metadata=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    return meta["checksum_sha256"]


def load_value_grid(path, expected=None):
    """Read a value grid written by :func:`save_value_grid` and check it.

    Checks the file opens, every array is there with consistent shapes, the checksum recorded at
    write time matches, and that the grid is the one ``expected`` describes: a
    :class:`safeinit.core.specs.GridSpec` (every field the metadata records, see
    :meth:`~safeinit.core.specs.GridSpec.recorded`), or a dict of metadata items (e.g.
    ``{"speed": 6.0}``). Raises :class:`DataFileError` naming the file otherwise.
    """
    path = Path(path)
    if not path.exists():
        raise DataFileError(f"{path}: value grid file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in ("x", "y", "psi", "values", "gradient")}
            meta = json.loads(str(data["metadata"]))
    except Exception as exc:  # zip, npy or JSON damage all mean the same thing to the user
        raise DataFileError(f"{path}: not a readable value grid ({type(exc).__name__}: {exc})") from exc
    if meta.get("checksum_sha256") != sha256_arrays(arrays):
        raise DataFileError(f"{path}: checksum mismatch, the value grid is corrupted")
    if hasattr(expected, "mismatches"):  # a GridSpec: one check of every recorded field
        wrong = expected.mismatches(meta)
        if wrong:
            raise DataFileError(f"{path}: value grid does not match its spec ({'; '.join(wrong)})")
        expected = None
    for key, want in (expected or {}).items():
        have = meta.get(key)
        if isinstance(want, (list, tuple)):
            have = list(have) if have is not None else None
            want = list(want)
        if have != want:
            raise DataFileError(f"{path}: metadata {key!r} is {have!r}, expected {want!r}")
    meta.pop("checksum_sha256")
    try:
        grid = ValueGrid(metadata=meta, **arrays)
    except ValueError as exc:
        raise DataFileError(f"{path}: {exc}") from exc
    if not np.all(np.isfinite(grid.values)):
        raise DataFileError(f"{path}: value grid holds non-finite values")
    return grid
