"""The meso domain: the outline of a micro scene's filaments, meshed with gmsh into a
FiPy ``Mesh2D``.

The outline of the quarter tow follows the tops of its filaments (see
:func:`quarter_outline`), closed by the two symmetry planes. For a lattice packing it
keeps the flat top of the filament rows and the steps where rows end: a rigid plate
meets a whole row at once, not the point of an ideal ellipse, and the force at small
strain depends on it. gmsh's Python API meshes the polygon with
triangles (no executable on ``PATH`` is needed); the mesh is handed to FiPy as vertex,
face and cell arrays.
"""
from __future__ import annotations

import numpy as np

__all__ = ["quarter_outline", "polygon_mesh", "polygon_triangles", "triangle_mesh", "MeshError"]


class MeshError(ValueError):
    """The meso domain cannot be built."""


def quarter_outline(X, diameter, centre=(0.0, 0.0), *, resolution=20):
    """Counter-clockwise polygon [m] of the quarter tow from filament centres ``X`` [m].

    The top of the outline is the upper envelope of the squares circumscribing the
    filament discs (a disc's top extended over its width), so a row of touching
    filaments gives a flat face at the height of their tops (where the plate meets
    them) and a step of one row where a row ends: no material is added above the
    filaments, as a convex hull would. Filaments left of or below ``centre`` are
    ignored (a full tow is cut to its first quadrant). The polygon starts at the
    centre; ``resolution`` is the number of samples per diameter.

    >>> X = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5]]) * 1e-5
    >>> quarter_outline(X, 1e-5) * 1e5
    array([[0., 0.],
           [2., 0.],
           [2., 1.],
           [1., 1.],
           [1., 2.],
           [0., 2.]])
    """
    X = np.asarray(X, float) - np.asarray(centre, float)
    r = diameter / 2
    X = X[(X[:, 0] >= -1e-9 * diameter) & (X[:, 1] >= -1e-9 * diameter)]
    if len(X) == 0:
        raise MeshError("no filament in the first quadrant of the tow")
    x_end = float((X[:, 0] + r).max())
    n = max(int(np.ceil(x_end / diameter * resolution)), 2)
    edges = np.linspace(0.0, x_end, n + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    top = np.zeros(n)
    for chunk in np.array_split(np.arange(len(X)), max(1, len(X) // 2000)):
        cover = np.abs(mid[None, :] - X[chunk, 0][:, None]) <= r
        top = np.maximum(top, np.max(np.where(cover, X[chunk, 1][:, None] + r, 0.0), axis=0))
    # corners of the step function, right to left
    change = np.flatnonzero(np.abs(np.diff(top)) > 1e-9 * diameter)
    verts = [[0.0, 0.0], [x_end, 0.0], [x_end, top[-1]]]
    for k in change[::-1]:
        verts += [[edges[k + 1], top[k + 1]], [edges[k + 1], top[k]]]
    verts.append([0.0, top[0]])
    poly = np.array(verts)
    return poly[_not_collinear(poly)]


def _not_collinear(poly):
    prev, nxt = np.roll(poly, 1, axis=0), np.roll(poly, -1, axis=0)
    u, v = poly - prev, nxt - poly
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    scale = np.linalg.norm(poly - prev, axis=1) * np.linalg.norm(nxt - poly, axis=1)
    return np.abs(cross) > 1e-9 * np.maximum(scale, 1e-300)


def ellipse_outline(X, diameter, centre=(0.0, 0.0), *, points=48):
    """Counter-clockwise polygon [m] of the quarter of the ellipse that envelops the
    filament centres ``X`` [m]: semi-axes = the largest |x|, |y| from ``centre`` plus
    half a diameter (the envelope the tow's Vf is measured on). For disordered
    packings, whose upper envelope is a jagged staircase of single filaments.

    >>> X = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]]) * 1e-5
    >>> p = ellipse_outline(X, 1e-5, points=4) * 1e5
    >>> np.round(p[[0, 1, -1]], 12).tolist()
    [[0.0, 0.0], [3.5, 0.0], [0.0, 1.5]]
    """
    X = np.asarray(X, float) - np.asarray(centre, float)
    a = float(np.abs(X[:, 0]).max()) + diameter / 2
    b = float(np.abs(X[:, 1]).max()) + diameter / 2
    t = np.linspace(0.0, np.pi / 2, points + 1)
    arc = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    arc[-1, 0] = 0.0
    return np.vstack([[0.0, 0.0], arc])


def polygon_mesh(polygon, size, *, min_vertex_spacing=None):
    """A FiPy ``Mesh2D`` of triangles filling ``polygon`` [m] with edge length ~``size``
    (see :func:`polygon_triangles`)."""
    return triangle_mesh(*polygon_triangles(polygon, size,
                                            min_vertex_spacing=min_vertex_spacing))


def polygon_triangles(polygon, size, *, min_vertex_spacing=None):
    """gmsh triangles of ``polygon`` [m]: vertices (nv, 2) [m] and triangles (nt, 3).

    Outline vertices closer than ``min_vertex_spacing`` (default ``size / 3``) to the
    previous kept one are merged, so that short hull edges do not force tiny cells.
    """
    import gmsh

    poly = np.asarray(polygon, float)
    if size <= 0 or not np.isfinite(size):
        raise MeshError(f"mesh size = {size!r} m: must be positive")
    spacing = size / 3 if min_vertex_spacing is None else min_vertex_spacing
    keep = [0]
    for i in range(1, len(poly)):
        if np.linalg.norm(poly[i] - poly[keep[-1]]) >= spacing:
            keep.append(i)
    if np.linalg.norm(poly[keep[-1]] - poly[0]) < spacing and len(keep) > 3:
        keep.pop()
    poly = poly[keep]
    if len(poly) < 3:
        raise MeshError("the outline has fewer than three vertices at this mesh size")
    scale = 1.0 / size                          # mesh in units of the cell size
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("tow")
        geo = gmsh.model.geo
        tags = [geo.addPoint(x * scale, y * scale, 0.0, 1.0) for x, y in poly]
        lines = [geo.addLine(tags[i], tags[(i + 1) % len(tags)]) for i in range(len(tags))]
        geo.addPlaneSurface([geo.addCurveLoop(lines)])
        geo.synchronize()
        gmsh.option.setNumber("Mesh.Algorithm", 6)          # Frontal-Delaunay
        gmsh.option.setNumber("Mesh.RandomFactor", 1e-9)
        gmsh.model.mesh.generate(2)
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        _, elem_nodes = gmsh.model.mesh.getElementsByType(2)
        gmsh.model.remove()
    finally:
        if own:
            gmsh.finalize()
    if len(elem_nodes) == 0 or len(node_tags) == 0:
        raise MeshError(f"gmsh made no triangles of the outline ({len(poly)} vertices, cell "
                        f"size {size:.3g} m): the outline is degenerate at this size")
    index = np.zeros(int(node_tags.max()) + 1, np.int64)
    index[node_tags.astype(np.int64)] = np.arange(len(node_tags))
    tri = index[np.asarray(elem_nodes, np.int64).reshape(-1, 3)]
    xy = coords.reshape(-1, 3)[:, :2] / scale
    used = np.unique(tri)
    renum = np.full(len(xy), -1)
    renum[used] = np.arange(len(used))
    return xy[used], renum[tri]


def triangle_mesh(vertices, triangles):
    """A FiPy ``Mesh2D`` from vertex coordinates (nv, 2) and triangles (nt, 3)."""
    from fipy.meshes.mesh2D import Mesh2D

    tri = np.asarray(triangles, np.int64)
    edges = np.sort(np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1)
                    .reshape(-1, 2), axis=1)
    faces, cell_faces = np.unique(edges, axis=0, return_inverse=True)
    cell_faces = cell_faces.reshape(-1, 3)
    return Mesh2D(np.asarray(vertices, float).T.copy(), faces.T.copy(), cell_faces.T.copy())
