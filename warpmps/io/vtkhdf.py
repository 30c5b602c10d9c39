"""Particle frames as a VTKHDF file (``CASE.vtkhdf``), for ParaView and VTK's ``vtkHDFReader``.

The file is a temporal (transient) composite dataset as the VTKHDF specification describes it
(https://docs.vtk.org/en/latest/vtk_file_formats/vtkhdf_file_format/), written with h5py only: a
MultiBlockDataSet of three blocks, each a temporal PolyData of its own, every particle one vertex
cell of the block its kind puts it in (kind names and codes: :data:`warpmps.model.KIND_NAMES`):

============  ===================================  ======================================
block         kinds                                point data
============  ===================================  ======================================
``water``     ``fluid``, ``inflow``                velocity, pressure, id, kind, diameter
``boundary``  ``wall``, ``dummy``, ``small_wall``  velocity, pressure, id, kind, diameter
``bodies``    ``rigid``, ``small_rigid``           the same, and ``body``
============  ===================================  ======================================

Each particle of a frame is in exactly one block, in the order the frame holds them; a particle
of kind ``removed`` (left behind by an outflow, no longer in the flow) is in none. A block may hold
no particle in some frames or in all (``bodies`` in a run without bodies). With F frames, N_b,k
particles of block b in frame k and P_b = sum_k N_b,k:

``/VTKHDF`` (group, its links' creation order tracked and indexed), attributes ``Version`` =
[2, 2] (int64; composite types are specified from 2.1 on) and ``Type`` = ``"MultiBlockDataSet"``
(a fixed-length ASCII string, null-padded, as every ``Type`` here). In it, in this order:

* ``Assembly`` (group, creation order tracked): the soft links ``Assembly/water``,
  ``Assembly/boundary``, ``Assembly/bodies`` -> ``/VTKHDF/<block>``: the blocks 0, 1, 2 of the
  multiblock, named so.
* ``water``, ``boundary``, ``bodies`` (groups), attributes ``Version`` = [2, 2] and ``Type`` =
  ``"PolyData"``, each holding a temporal PolyData in which every frame is one time step of one
  part:

  * ``NumberOfPoints`` [F] (int64): N_b,k.
  * ``Points`` [P_b, 3] (float32, m): the block's particle positions, the frames one after another.
  * ``Vertices/NumberOfCells``, ``Vertices/NumberOfConnectivityIds`` [F] (int64): N_b,k;
    ``Vertices/Connectivity`` [P_b] (int64): 0, ..., N_b,k - 1 for each frame; ``Vertices/Offsets``
    (int64): 0, 1, ..., N_b,k for each frame (N_b,k + 1 values), except that a frame of no particle
    has the two values 0, 0 (the part's one offset 0 and one unused value, see below).
  * ``Lines``, ``Polygons``, ``Strips``: the same four datasets for cells there are none of:
    ``NumberOfCells`` and ``NumberOfConnectivityIds`` [F] zeros, ``Offsets`` [F] zeros (one value a
    part), ``Connectivity`` [0].
  * ``PointData/velocity`` [P_b, 3] (float32, m/s), ``PointData/pressure`` [P_b] (float32, Pa),
    ``PointData/id`` [P_b] (int32, the particle's id), ``PointData/kind`` [P_b] (int8, the kind
    code; the names are also in the ``kinds`` attribute of ``PointData``),
    ``PointData/diameter`` [P_b] (float32, m); in ``bodies`` also ``PointData/body`` [P_b] (int32,
    the index of the particle's body: the frames file's ``body`` column, -1 throughout when the
    frames file predates that column). Each array with units carries a ``units`` attribute.
  * In ``bodies`` only, when the frames hold body poses (K > 0 bodies): ``FieldData/body_position``
    [F K, 3] (float64, m: the bodies' centres of mass, K rows a frame, in body order) and
    ``FieldData/body_orientation`` [F K, 4] (float64: unit quaternions x, y, z, w, body frame to
    world), as the frames file holds them.
  * ``Steps`` (group), attribute ``NSteps`` = F (int64):
    ``Values`` [F] (float64, s): the frame times, the same in every block;
    ``NumberOfParts`` [F] (int64): ones; ``PartOffsets`` [F] (int64): k (the part of step k);
    ``PointOffsets`` [F] (int64): N_b,0 + ... + N_b,k-1, the first row of step k in ``Points``;
    ``CellOffsets`` [F, 4] and ``ConnectivityIdOffsets`` [F, 4] (int64), columns Vertices, Lines,
    Polygons, Strips; ``ConnectivityIdOffsets`` Vertices: N_b,0 + ... + N_b,k-1; ``CellOffsets``
    Vertices: max(N_b,0, 1) + ... + max(N_b,k-1, 1), so that ``Vertices/Offsets`` of step k starts
    at row ``CellOffsets`` + k (the reader adds the part index); 0 in the other columns;
    ``PointDataOffsets/<name>`` [F] (int64) for each point array: the same as ``PointOffsets``;
    with the body poses, ``FieldDataOffsets/<name>`` [F] (int64): k K, and
    ``FieldDataSizes/<name>`` [F, 2] (int64): (components, tuples) = (3, K) and (4, K).

* ``Steps`` (group, no ``Type``), attribute ``NSteps`` = F (int64), and ``Values`` [F] (float64,
  s): the frame times once more, for the whole collection (see below). Having no ``Type``, it is
  no block (the specification's empty block, which the assembly does not name).

All quantities are SI: metres, metres per second, pascals, seconds.

Axes: the world's, as in the USD stage. A scene on a slope (a ``slope_angle`` in its run file,
the bridge's channel frame: x down the bed, z normal to it) is stored turned by the slope angle
about +y, as the stage's ``/World`` rotateY turns it, so that ParaView shows the bed descending
and the water surfaces level as they are. Positions, velocities, body positions and body
orientations are all turned; the run file and the frames file keep the channel frame.

Written this way for VTK 9.7 (the version the tests read it with), whose ``vtkHDFReader`` has
three quirks:

* Temporal composite files: the reader sets the number of steps from ``/VTKHDF/Steps`` each time
  it makes its output object (RequestDataObject), and from the blocks' ``Steps`` only when it
  reads the file's information (RequestInformation). Its first information pass also fills its
  array selection, which marks it modified, so the next pass (a second ``UpdateInformation``, or
  ParaView's ``UpdatePipelineInformation`` then ``UpdatePipeline(time)`` through a filter) makes
  the output object again but does not read the information again. Without a top-level ``Steps``
  (the specification has none for composite files, and VTK's own ``vtkHDFWriter`` writes none)
  the reader then takes the file for static until something modifies it: every time asked for
  gets step 0, labelled with the time asked. The top-level ``Steps`` above keeps the count. A
  PartitionedDataSetCollection cannot carry it (the reader takes every child of ``/VTKHDF`` but
  ``Assembly`` for one of its datasets and fails on it), hence a MultiBlockDataSet, whose blocks
  the reader finds through ``Assembly`` alone.
* Temporal PolyData: it finds the ``Offsets`` rows of step k by counting the parts before it whose
  cells start before ``CellOffsets`` of step k, so with the plain layout (one offset for a part of
  no cell, ``CellOffsets`` the cells before) it misplaces the vertex cells of the step after a
  step of no point (in its own writer's files too). Counting a part of no cell as one cell slot,
  with one unused offset, keeps the two counts equal; ``Offsets`` still starts where
  ``CellOffsets`` + k says, so a reader that follows the specification reads the same.
* Field data of the blocks of a composite file is not put in the reader's field array selection
  (fixed in VTK after 9.7), so the body poses are read only when enabled by name:
  ``reader.GetFieldDataArraySelection().EnableArray("body_position")`` (and
  ``"body_orientation"``) before ``Update``. h5py reads them in any case.

With one frame the reader treats the file as static (it ignores ``Steps``), which reads the same.
"""

from __future__ import annotations

import math
import os

import h5py
import numpy as np

from ..model import KIND_NAMES
from . import ensure_parent, replaced_atomically

VERSION = (2, 2)
POINT_ARRAYS = (("velocity", 3, np.float32, "m/s"), ("pressure", 0, np.float32, "Pa"), ("id", 0, np.int32, None),
                ("kind", 0, np.int8, None), ("diameter", 0, np.float32, "m"))
BODY_ARRAY = ("body", 0, np.int32, None)
"""The extra point array of the ``bodies`` block."""
BLOCKS = (("water", ("fluid", "inflow")), ("boundary", ("wall", "dummy", "small_wall")), ("bodies", ("rigid", "small_rigid")))
"""(block name, its particle kinds), in block order."""
LEFT_OUT = ("removed",)
"""Kinds in no block."""
POSE_ARRAYS = (("body_position", 3, "m"), ("body_orientation", 4, None))
"""Field data of the ``bodies`` block: (name, components, units)."""
TOPOLOGIES = ("Vertices", "Lines", "Polygons", "Strips")  # the order of the columns of CellOffsets / ConnectivityIdOffsets


def _block_of_code():
    """Block index of each kind code (-1: in no block)."""
    table = np.full(max(KIND_NAMES.values()) + 1, -2, np.int64)
    for b, (_, kinds) in enumerate(BLOCKS):
        table[[KIND_NAMES[k] for k in kinds]] = b
    table[[KIND_NAMES[k] for k in LEFT_OUT]] = -1
    assert not (table == -2).any(), "a kind in no block and not left out"
    return table


def _first(counts):
    """Start of each block when blocks of ``counts`` rows are laid one after another."""
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)[:-1]]).astype(np.int64)


def _check_rows(k, rows):
    n = len(rows["position"])
    pos = np.asarray(rows["position"])
    if pos.shape != (n, 3):
        raise ValueError(f"frame {k}: position has shape {pos.shape}, expected ({n}, 3)")
    for name, width, _, _ in POINT_ARRAYS + (BODY_ARRAY,):
        if name not in rows and name == "body":
            continue  # a frames file written before the body column
        a = np.asarray(rows[name])
        want = (n, width) if width else (n,)
        if a.shape != want:
            raise ValueError(f"frame {k}: {name} has shape {a.shape}, expected {want} (as position's {n} rows)")
    return n


def _split(k, rows, table):
    """Row indices of each block in frame ``k`` (stable: the frame's order)."""
    kind = np.asarray(rows["kind"]).astype(np.int64)
    bad = (kind < 0) | (kind >= len(table))
    if bad.any():
        raise ValueError(f"frame {k}: unknown particle kind code {int(kind[bad][0])} (codes: {KIND_NAMES})")
    block = table[kind]
    return [np.flatnonzero(block == b) for b in range(len(BLOCKS))]


def _poses(frames):
    """(positions [F, K, 3], orientations [F, K, 4]) of the frames' bodies, or None when they hold none."""
    have = [fr[2] is not None and fr[3] is not None for fr in frames]
    if not any(have):
        return None
    if not all(have):
        raise ValueError(f"body poses in frame {have.index(True)} but none in frame {have.index(False)}")
    try:
        pos = np.stack([np.asarray(fr[2], np.float64) for fr in frames])
        quat = np.stack([np.asarray(fr[3], np.float64) for fr in frames])
    except ValueError as e:
        raise ValueError(f"the body poses change shape between frames: {e}") from None
    if pos.ndim != 3 or pos.shape[2] != 3 or quat.shape != pos.shape[:2] + (4,):
        raise ValueError(f"body positions {pos.shape[1:]} and orientations {quat.shape[1:]} a frame, expected (K, 3) and (K, 4)")
    return (pos, quat) if pos.shape[1] else None


def _dataset(g, name, data, unit=None):
    data = np.asarray(data)
    # an empty dataset is made chunked (resizable), as VTK's writer makes every dataset
    ds = g.create_dataset(name, data=data, maxshape=(None,) + data.shape[1:]) if data.size == 0 else g.create_dataset(name, data=data)
    if unit is not None:
        ds.attrs["units"] = unit
    return ds


def _write_block(g, times, counts, arrays, poses=None):
    """Fill block group ``g``: a temporal PolyData of ``counts`` [F] points a step, ``arrays``
    {name: (rows of all steps, units)} (``position`` the points), ``poses`` None or (positions
    [F, K, 3], orientations [F, K, 4]) as field data."""
    nf = len(counts)
    g.attrs.create("Version", np.array(VERSION, np.int64))
    g.attrs.create("Type", np.bytes_("PolyData"))  # numpy S8: fixed length, ASCII, null-padded
    start = _first(counts)
    slots = np.maximum(counts, 1)  # a step of no point still takes one cell slot (see the module docstring)
    g.create_dataset("NumberOfPoints", data=counts)
    _dataset(g, "Points", arrays["position"][0], "m")
    for topo in TOPOLOGIES:
        t = g.create_group(topo)
        if topo == "Vertices":
            cells = counts
            offsets = np.concatenate([np.arange(n + 1, dtype=np.int64) if n else np.zeros(2, np.int64) for n in counts])
            conn = np.concatenate([np.arange(n, dtype=np.int64) for n in counts])
        else:
            cells = np.zeros(nf, np.int64)
            offsets = np.zeros(nf, np.int64)  # one part of no cell a step: its Offsets is the single value 0
            conn = np.zeros(0, np.int64)
        t.create_dataset("NumberOfCells", data=cells)
        t.create_dataset("NumberOfConnectivityIds", data=cells)  # one point id per vertex cell
        _dataset(t, "Offsets", offsets)
        _dataset(t, "Connectivity", conn)
    pd = g.create_group("PointData")
    pd.attrs["kinds"] = ", ".join(f"{name}={code}" for name, code in KIND_NAMES.items())
    names = [name for name in arrays if name != "position"]
    for name in names:
        _dataset(pd, name, *arrays[name])
    steps = g.create_group("Steps")
    steps.attrs.create("NSteps", np.int64(nf))
    steps.create_dataset("Values", data=times).attrs["units"] = "s"
    steps.create_dataset("NumberOfParts", data=np.ones(nf, np.int64))
    steps.create_dataset("PartOffsets", data=np.arange(nf, dtype=np.int64))
    steps.create_dataset("PointOffsets", data=start)
    cell_offsets = np.zeros((nf, len(TOPOLOGIES)), np.int64)
    cell_offsets[:, 0] = _first(slots)
    conn_offsets = np.zeros((nf, len(TOPOLOGIES)), np.int64)
    conn_offsets[:, 0] = start  # Vertices: one connectivity id per point
    steps.create_dataset("CellOffsets", data=cell_offsets)
    steps.create_dataset("ConnectivityIdOffsets", data=conn_offsets)
    pdo = steps.create_group("PointDataOffsets")
    for name in names:
        pdo.create_dataset(name, data=start)
    if poses is not None:
        fd = g.create_group("FieldData")
        fdo = steps.create_group("FieldDataOffsets")
        fds = steps.create_group("FieldDataSizes")
        nb = poses[0].shape[1]
        for (name, width, unit), value in zip(POSE_ARRAYS, poses):
            _dataset(fd, name, value.reshape(nf * nb, width), unit)
            fdo.create_dataset(name, data=np.arange(nf, dtype=np.int64) * nb)
            fds.create_dataset(name, data=np.tile(np.array([width, nb], np.int64), (nf, 1)))


def _turned(frames, slope_angle):
    """The frames turned by slope_angle (rad) about +y (the USD stage's /World rotateY): positions,
    velocities and body centres p' = R p, body orientations q' = q_R q."""
    from ..bodies import quat_from_axis_angle, quat_mul, quat_to_matrix

    qr = quat_from_axis_angle((0.0, 1.0, 0.0), slope_angle)
    R = quat_to_matrix(qr)

    def turn(a, dtype):
        return (np.asarray(a, np.float64).reshape(-1, 3) @ R.T).astype(dtype)

    out = []
    for t, rows, bp, bo in frames:
        rows = dict(rows)
        for name in ("position", "velocity"):
            if name in rows:
                rows[name] = turn(rows[name], np.asarray(rows[name]).dtype)
        q = None if bo is None else quat_mul(qr, np.asarray(bo, np.float64).reshape(-1, 4).T).T  # one product per body
        out.append((t, rows, None if bp is None else turn(bp, np.float64), q))
    return out


def _check_slope(slope_angle):
    """A slope angle (rad) is a finite real number in [-pi/2, pi/2] (not a bool, not text)."""
    import numbers

    ok = isinstance(slope_angle, numbers.Real) and not isinstance(slope_angle, (bool, np.bool_))
    if not ok or not (math.isfinite(slope_angle) and abs(slope_angle) <= 0.5 * math.pi):
        raise ValueError(f"slope_angle = {slope_angle!r}: allowed a number in [-pi/2, pi/2] (rad), the channel's slope")


VTKHDF_SUFFIXES = (".vtkhdf", ".hdf")
"""The suffixes ParaView opens as VTKHDF (its reader picks files by suffix)."""


def _check_out(out_path):
    out_path = os.fspath(out_path)
    if os.path.splitext(out_path)[1].lower() not in VTKHDF_SUFFIXES:
        raise ValueError(f"out_path = {out_path!r}: a VTKHDF file is named .vtkhdf (or .hdf), the suffixes ParaView opens it by")
    return out_path


def write_vtkhdf(frames, out_path, slope_angle=0.0):
    """Write ``frames`` (what :func:`warpmps.io.frames.read_frames` yields: (time, rows, body
    positions, body orientations) per frame) to ``out_path`` as a temporal VTKHDF
    MultiBlockDataSet of the blocks ``water``, ``boundary`` and ``bodies`` (the layout in this
    module's docstring). Rows without a ``body`` column (older frames files) are written
    with ``body`` = -1. The file is written beside ``out_path`` and moved there when whole. Returns
    the path. A ValueError naming ``out_path`` is raised (and nothing written) when ``frames``
    holds no frame; one naming the frame when a frame's rows disagree in length or hold an unknown
    kind code. slope_angle (rad): the frames are in a channel frame on that slope, and are written
    turned into the world's axes (see the module docstring)."""
    out_path = _check_out(out_path)
    _check_slope(slope_angle)
    frames = list(frames)
    if not frames:
        raise ValueError(f"no frame to write to {out_path}: the frames list is empty")
    if slope_angle:
        frames = _turned(frames, float(slope_angle))
    times = np.array([float(fr[0]) for fr in frames], np.float64)
    table = _block_of_code()
    sizes = [_check_rows(k, fr[1]) for k, fr in enumerate(frames)]
    split = [_split(k, fr[1], table) for k, fr in enumerate(frames)]
    poses = _poses(frames)

    def rows_of(b, name, dtype, width):
        parts = []
        for (_, rows, _, _), n, sel in zip(frames, sizes, split):
            a = np.asarray(rows[name], dtype) if name in rows else np.full(n, -1, dtype)  # body: -1 without the column
            parts.append(a.reshape((-1, width) if width else (-1,))[sel[b]])
        return np.concatenate(parts)

    ensure_parent(out_path)
    with replaced_atomically(out_path) as tmp:
        with h5py.File(tmp, "w") as f:
            root = f.create_group("VTKHDF", track_order=True)
            root.attrs.create("Version", np.array(VERSION, np.int64))
            root.attrs.create("Type", np.bytes_("MultiBlockDataSet"))
            assembly = root.create_group("Assembly", track_order=True)
            for b, (block, _) in enumerate(BLOCKS):
                assembly[block] = h5py.SoftLink(f"/VTKHDF/{block}")
                counts = np.array([len(sel[b]) for sel in split], np.int64)
                arrays = {"position": (rows_of(b, "position", np.float32, 3), "m")}
                for name, width, dtype, unit in POINT_ARRAYS + ((BODY_ARRAY,) if block == "bodies" else ()):
                    arrays[name] = (rows_of(b, name, dtype, width), unit)
                _write_block(root.create_group(block), times, counts, arrays, poses if block == "bodies" else None)
            steps = root.create_group("Steps")  # the collection's step count, for VTK 9.7 (module docstring)
            steps.attrs.create("NSteps", np.int64(len(frames)))
            steps.create_dataset("Values", data=times).attrs["units"] = "s"
    return out_path


def export_vtkhdf(frames_path, out_path, slope_angle=None):
    """Read the frames file ``frames_path`` (``CASE.frames.h5``) and write it to ``out_path`` as
    VTKHDF (:func:`write_vtkhdf`). slope_angle (rad): None takes the ``slope_angle`` attribute of
    the run file beside it (``CASE.h5``; 0 where there is none). A ValueError naming
    ``frames_path`` is raised when it holds no frame. Returns ``out_path``."""
    from .frames import read_frames

    _check_out(out_path)
    if slope_angle is not None:
        _check_slope(slope_angle)
    frames = list(read_frames(frames_path))
    if not frames:
        raise ValueError(f"{os.fspath(frames_path)} holds no frame: nothing to export to {os.fspath(out_path)}")
    if slope_angle is None:
        slope_angle = 0.0
        run = os.fspath(frames_path)
        run = run[: -len(".frames.h5")] + ".h5" if run.endswith(".frames.h5") else None
        if run is not None and os.path.exists(run):
            with h5py.File(run, "r") as f:
                slope_angle = float(f.attrs.get("slope_angle", 0.0))
    return write_vtkhdf(frames, out_path, slope_angle=slope_angle)
