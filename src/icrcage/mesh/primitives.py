"""Generated test objects: Blender-style ico-spheres and an axis-aligned box.

The thesis's spheres (Sphere S, M, L and Sphere: 320, 1280, 5120 and 20480 triangles) were made
with Blender's "Add > Mesh > Ico Sphere" of 2015. That operator does not subdivide recursively (as
``trimesh.creation.icosphere`` does): it cuts every edge of a regular icosahedron once into
``m = 2 ** (subdivisions - 1)`` pieces, fills each face with the uniform triangular grid and puts
the grid on the sphere. The two constructions give different triangles, and ICR results depend on
the exact arrangement of triangles, so we build Blender's.

Every coordinate is float64 and computed by one fixed expression per vertex (no trigonometry, no
order-dependent sums), so two builds, on any machine, are bit-identical: ICR results move with
perturbations of 3e-8.
"""

from __future__ import annotations

import numpy as np

__all__ = ["icosahedron", "ico_sphere", "box"]


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """The regular icosahedron inscribed in the unit sphere, oriented as Blender's.

    Two vertices on the z axis (index 0 at the bottom, 11 at the top), two rings of five at
    ``z = -+1/sqrt(5)``; the lower ring starts at azimuth -36 degrees, the upper one at -72.

    Returns
    -------
    vertices : (12, 3) float64
      Corners, ``|v| = 1`` to rounding.
    faces : (20, 3) int64
      Triangles in lexicographic order of their sorted corner indices, each wound
      counter-clockwise seen from outside.
    """
    s5 = np.sqrt(5.0)
    r, z = 2.0 / s5, 1.0 / s5
    # closed forms instead of cos/sin: sqrt is correctly rounded everywhere, libm trig is not
    c36, s36 = (1.0 + s5) / 4.0, np.sqrt(10.0 - 2.0 * s5) / 4.0
    c72, s72 = (s5 - 1.0) / 4.0, np.sqrt(10.0 + 2.0 * s5) / 4.0
    vertices = np.array(
        [
            [0.0, 0.0, -1.0],
            [r * c36, -r * s36, -z],
            [-r * c72, -r * s72, -z],
            [-r, 0.0, -z],
            [-r * c72, r * s72, -z],
            [r * c36, r * s36, -z],
            [r * c72, -r * s72, z],
            [-r * c36, -r * s36, z],
            [-r * c36, r * s36, z],
            [r * c72, r * s72, z],
            [r, 0.0, z],
            [0.0, 0.0, 1.0],
        ],
        dtype=np.float64,
    )
    # faces are the triples of mutually adjacent corners; adjacent corners are at the edge
    # length 4/sqrt(10 + 2 sqrt 5) ~ 1.05, the next distance is ~ 1.70
    d2 = ((vertices[:, None, :] - vertices[None, :, :]) ** 2).sum(axis=-1)
    adjacent = np.abs(d2 - d2[0, 1]) < 1e-9
    triples = [
        (a, b, c)
        for a in range(12)
        for b in range(a + 1, 12)
        if adjacent[a, b]
        for c in range(b + 1, 12)
        if adjacent[a, c] and adjacent[b, c]
    ]
    faces = np.array(triples, dtype=np.int64)
    # the centroid of a face points outward: flip the faces whose normal points in
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = (normal * tri.sum(axis=1)).sum(axis=1) < 0.0
    faces[inward] = faces[inward][:, ::-1]
    return vertices, faces


def ico_sphere(grid: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Blender's ico-sphere: each icosahedron face cut into a ``grid x grid`` triangle grid.

    Blender's ``subdivisions = s`` is ``grid = 2 ** (s - 1)``: grid 4, 8, 16, 32 give 320, 1280,
    5120 and 20480 triangles. Grid points are the barycentric lattice points of the flat face,
    then projected onto the sphere.

    A vertex on an icosahedron edge or corner is computed once, from the edge's two corners in
    increasing index order, so both faces meeting there index the very same vertex: the mesh is
    closed and manifold by construction, with no merging by tolerance.

    Parameters
    ----------
    grid : int
      Cuts per icosahedron edge, >= 1.
    radius : float
      Sphere radius; points are ``radius * p / |p|``.

    Returns
    -------
    vertices : (10 * grid**2 + 2, 3) float64
      Corners first, then edge points (edges in lexicographic order), then face interiors.
    faces : (20 * grid**2, 3) int64
      Counter-clockwise seen from outside; grouped by icosahedron face, row by row.
    """
    m = int(grid)
    if m < 1 or m != grid:
        raise ValueError(f"grid must be a positive integer, got {grid!r}")
    corners, ico_faces = icosahedron()

    edges = np.unique(np.sort(ico_faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    edge_id = {(int(a), int(b)): e for e, (a, b) in enumerate(edges)}

    # edge points, t = 1 .. m-1 steps from the lower-index corner: ((m - t) P + t Q) / m
    t = np.arange(1, m, dtype=np.float64)[None, :, None]
    p, q = corners[edges[:, 0]][:, None, :], corners[edges[:, 1]][:, None, :]
    edge_points = (((m - t) * p + t * q) / m).reshape(-1, 3)
    n_edge = m - 1
    edge_base = len(corners)
    interior_base = edge_base + len(edges) * n_edge

    # lattice of one face: point (i, j) has barycentric counts (m - i - j, i, j) on (A, B, C)
    ii, jj = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
    inside = ii + jj <= m
    li, lj = ii[inside], jj[inside]
    counts = np.stack([m - li - lj, li, lj], axis=1)
    is_interior = (counts > 0).all(axis=1)
    n_interior = int(is_interior.sum())

    up = (li + lj <= m - 1)
    down = (li + lj <= m - 2)
    lattice_index = np.full((m + 1, m + 1), -1, dtype=np.int64)
    lattice_index[li, lj] = np.arange(len(li))
    tri_up = np.stack(
        [lattice_index[li[up], lj[up]], lattice_index[li[up] + 1, lj[up]],
         lattice_index[li[up], lj[up] + 1]], axis=1)
    tri_down = np.stack(
        [lattice_index[li[down] + 1, lj[down]], lattice_index[li[down] + 1, lj[down] + 1],
         lattice_index[li[down], lj[down] + 1]], axis=1)
    # rows of the grid: order triangles by (i, j) with the up triangle before the down one
    key_up = (li[up] * (m + 1) + lj[up]) * 2
    key_down = (li[down] * (m + 1) + lj[down]) * 2 + 1
    local_faces = np.concatenate([tri_up, tri_down])[np.argsort(np.concatenate([key_up, key_down]),
                                                                kind="stable")]

    interior_points = []
    faces = []
    for f, abc in enumerate(ico_faces):
        order = np.argsort(abc)  # corners in increasing global index: the canonical frame
        s = abc[order]
        w = counts[:, order]  # counts on (s0, s1, s2)
        # interior points from the sorted corners, in one fixed expression
        wi = w[is_interior].astype(np.float64)
        cs = corners[s]
        interior_points.append(
            ((wi[:, 0:1] * cs[0] + wi[:, 1:2] * cs[1]) + wi[:, 2:3] * cs[2]) / m)

        glob = np.empty(len(li), dtype=np.int64)
        glob[is_interior] = interior_base + f * n_interior + np.arange(n_interior)
        nonzero = counts > 0
        n_nonzero = nonzero.sum(axis=1)
        at_corner = n_nonzero == 1
        glob[at_corner] = abc[np.argmax(nonzero[at_corner], axis=1)]
        for x, y in ((0, 1), (1, 2), (2, 0)):
            on_edge = (n_nonzero == 2) & nonzero[:, x] & nonzero[:, y]
            a, b = int(abc[x]), int(abc[y])
            hi = y if a < b else x
            e = edge_id[(min(a, b), max(a, b))]
            steps = counts[on_edge, hi]  # steps from the lower-index corner towards the higher
            glob[on_edge] = edge_base + e * n_edge + steps - 1
        faces.append(glob[local_faces])

    vertices = np.concatenate([corners, edge_points] + interior_points)
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    norm = np.sqrt(x * x + y * y + z * z)
    vertices = vertices / norm[:, None]
    if radius != 1.0:
        vertices = vertices * float(radius)
    return np.ascontiguousarray(vertices), np.concatenate(faces).astype(np.int64)


def box(size: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned cube centred at the origin (Blender's default cube has ``size = 2``).

    Returns
    -------
    vertices : (8, 3) float64
    faces : (12, 3) int64
      Counter-clockwise seen from outside.
    """
    import trimesh

    mesh = trimesh.creation.box(extents=(size, size, size))
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
