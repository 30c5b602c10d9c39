"""Scene geometry: which points lie inside a closed triangle mesh.

A point p is inside the mesh when its generalised winding number,

    w(p) = (1 / 4 pi) sum_t Omega_t(p),

the sum over triangles t of the signed solid angle Omega_t that t subtends at p, is above 1/2
(w = 1 inside and 0 outside a closed, outward-oriented mesh). Warp evaluates it with the fast
winding number (a dipole approximation of far triangles) in
``wp.mesh_query_point_sign_winding_number``, which needs the ``wp.Mesh`` built with
``support_winding_number=True``. The query reports no result (taken as outside) when no face is
closer than ``max_dist``, so the caller passes a ``max_dist`` larger than the distance from any point
to the mesh. Points on the surface are undefined (either answer).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def mesh_inside(
    mesh: wp.uint64,
    max_dist: float,
    points: wp.array(dtype=wp.vec3),
    inside: wp.array(dtype=wp.int32),
):
    """inside[i] = 1 if points[i] is inside the closed triangle mesh ``mesh`` (generalised winding
    number above 1/2), else 0; 0 also when no face lies within ``max_dist`` (m) of the point."""
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, points[i], max_dist)
    flag = int(0)
    if q.result:
        if q.sign < 0.0:
            flag = 1
    inside[i] = flag
