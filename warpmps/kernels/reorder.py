"""Reordering of particle arrays by grid cell, for memory coherence of the neighbour loops.

``cell_keys`` gives each active particle the linear index of its cell in a (dx, dy, dz) grid
(periodic wrap of the integer cell coordinates, as a hash grid does), and a removed particle
(outflow) the largest key, so that sorting also compacts: removed slots go to the end; after a radix sort of
(key, slot) pairs, ``gather_*`` writes out[i] = in[order[i]] for every per-particle array.
"""

import warp as wp

from .common import REMOVED

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def cell_keys(
    count: wp.array(dtype=wp.int32),
    cell_size: float,
    dims: wp.vec3i,
    particle_kind: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    keys: wp.array(dtype=wp.int32),
    values: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if i >= count[0]:
        return
    x = particle_x[i]
    cx = int(wp.floor(x[0] / cell_size)) % dims[0]
    cy = int(wp.floor(x[1] / cell_size)) % dims[1]
    cz = int(wp.floor(x[2] / cell_size)) % dims[2]
    if cx < 0:
        cx += dims[0]
    if cy < 0:
        cy += dims[1]
    if cz < 0:
        cz += dims[2]
    keys[i] = (cz * dims[1] + cy) * dims[0] + cx
    if particle_kind[i] == REMOVED:
        keys[i] = 2147483647
    values[i] = i


@wp.kernel
def gather_float(count: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32), src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    i = wp.tid()
    if i < count[0]:
        dst[i] = src[order[i]]


@wp.kernel
def gather_int(count: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.int32)):
    i = wp.tid()
    if i < count[0]:
        dst[i] = src[order[i]]


@wp.kernel
def gather_vec3(count: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.vec3), dst: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    if i < count[0]:
        dst[i] = src[order[i]]
