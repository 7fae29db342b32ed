"""Triangle meshes of a spoked wheel: planar rings and spokes, zipped and extruded.

The spoked wheel is made of cells of different thickness (rim, hub, spokes) sharing one
planar triangulation; `spoked_mesh` builds it, extrudes each cell to its thickness and
closes the steps between cells, so the mesh is watertight.
"""

from __future__ import annotations

import math

import numpy as np


def _circle_angles(n: int, edges: list[float]) -> np.ndarray:
    """Uniform angles k·2π/n, less those within ¼ step of an edge, plus the edges (sorted)."""
    step = 2 * math.pi / n
    uni = np.arange(n) * step
    at = np.mod(np.asarray(edges), 2 * math.pi)
    gap = np.abs((uni[:, None] - at[None, :] + math.pi) % (2 * math.pi) - math.pi)
    return np.sort(np.concatenate((uni[gap.min(axis=1) > 0.25 * step], at)))


def spoked_mesh(R, ri, rh, rb, n_spokes, w, thick, n):
    """2-D conforming triangulation (rim ring, hub, spokes), each cell extruded to its thickness.

    Every circle is an inscribed polyline through the uniform angles and the spoke edges
    (no side longer than 1.25 steps of 2π/n); a spoke is the strip |y| < w/2 between the
    hub's and the rim's polylines, zipped across by the lateral coordinate y.
    """
    phis = 2 * math.pi * np.arange(n_spokes) / n_spokes
    a_i, a_h = math.asin(w / (2 * ri)), math.asin(w / (2 * rh))
    pts: list = []

    def ring(radius, angles):
        start = len(pts)
        pts.extend(zip(radius * np.cos(angles), radius * np.sin(angles)))
        return np.arange(start, len(pts)), angles

    uniform = 2 * math.pi * np.arange(n) / n
    outer = ring(R, uniform)
    inner = ring(ri, _circle_angles(n, [p + s * a_i for p in phis for s in (-1, 1)]))
    hub = ring(rh, _circle_angles(n, [p + s * a_h for p in phis for s in (-1, 1)]))
    cells = [(_zipper(inner, outer), thick[0])]
    if rb > 0:
        cells.append((_zipper(ring(rb, uniform), hub), thick[1]))
    else:
        pts.append((0.0, 0.0))
        c, idx = len(pts) - 1, hub[0]
        cells.append(([(c, idx[k], idx[(k + 1) % len(idx)]) for k in range(len(idx))], thick[1]))
    for p in phis:
        chains = []
        for (idx, ang), a, r in ((hub, a_h, rh), (inner, a_i, ri)):
            rel = (ang - p + math.pi) % (2 * math.pi) - math.pi
            sel = np.abs(rel) <= a + 1e-12
            order = np.argsort(rel[sel])
            chains.append((idx[sel][order], r * np.sin(rel[sel][order])))
        cells.append((_zip_open(*chains[0], *chains[1]), thick[2]))
    tris = [t for tri_list, _ in cells for t in tri_list]
    half = [h / 2 for tri_list, h in cells for _ in tri_list]
    return _stepped_extrusion(np.asarray(pts), np.asarray(tris), np.asarray(half))


def _zip_open(ia, ka, ib, kb):
    """Triangles zipping two open chains with ascending keys: (a_i, b_j, b_j+1) or (a_i, b_j, a_i+1).

    With chain a on the left of the direction a → b and keys increasing upward, the
    triangles are counter-clockwise seen with b on the right (normal to the right of a → b).
    """
    out, i, j = [], 0, 0
    while i < len(ia) - 1 or j < len(ib) - 1:
        if j < len(ib) - 1 and (i == len(ia) - 1 or kb[j + 1] <= ka[i + 1]):
            out.append((ia[i], ib[j], ib[j + 1]))
            j += 1
        else:
            out.append((ia[i], ib[j], ia[i + 1]))
            i += 1
    return out


def _zipper(a, b):
    """CCW triangles between two closed rings (indices, angles) a (inner) and b (outer)."""
    (ia, ta), (ib, tb) = a, b
    out, i, j, na, nb = [], 0, 0, len(ia), len(ib)
    while i < na or j < nb:
        next_a = ta[i + 1] if i + 1 < na else 2 * math.pi + ta[0]
        next_b = tb[j + 1] if j + 1 < nb else 2 * math.pi + tb[0]
        if j < nb and (i >= na or next_b <= next_a):
            out.append((ia[i % na], ib[j], ib[(j + 1) % nb]))
            j += 1
        else:
            out.append((ia[i], ib[j % nb], ia[(i + 1) % na]))
            i += 1
    return out


def _stepped_extrusion(pts, tris, half):
    """Extrude each CCW triangle to z ∈ [−half, half]; walls where thicknesses differ.

    Each wall is zipped between the two vertical vertex columns at its edge, with every
    level present there, so the surface is closed and has no T-junctions.
    """
    import trimesh
    levels: dict[int, set[float]] = {}
    for t, h in zip(tris, half):
        for v in t:
            levels.setdefault(int(v), set()).update((h, -h))
    index: dict[tuple[int, float], int] = {}
    verts: list[tuple[float, float, float]] = []
    for v in sorted(levels):
        for z in sorted(levels[v]):
            index[(v, z)] = len(verts)
            verts.append((pts[v][0], pts[v][1], z))
    faces: list[tuple[int, int, int]] = []
    sides: dict[tuple[int, int], dict[tuple[int, int], float]] = {}
    for (a, b, c), h in zip(tris.tolist(), half.tolist()):
        faces.append((index[(a, h)], index[(b, h)], index[(c, h)]))
        faces.append((index[(a, -h)], index[(c, -h)], index[(b, -h)]))
        for u, v in ((a, b), (b, c), (c, a)):
            sides.setdefault((min(u, v), max(u, v)), {})[(u, v)] = h
    for (p, q), owners in sides.items():
        h_left, h_right = owners.get((p, q), 0.0), owners.get((q, p), 0.0)
        if h_left == h_right:
            continue
        u, v = (p, q) if h_left > h_right else (q, p)   # solid on the left of u → v
        lo, hi = sorted((h_left, h_right))
        for z0, z1 in (((-hi, hi),) if lo == 0.0 else ((lo, hi), (-hi, -lo))):
            cu = [index[(u, z)] for z in sorted(levels[u]) if z0 <= z <= z1]
            cv = [index[(v, z)] for z in sorted(levels[v]) if z0 <= z <= z1]
            faces.extend(_zip_open(cu, [verts[k][2] for k in cu], cv, [verts[k][2] for k in cv]))
    return trimesh.Trimesh(np.asarray(verts), np.asarray(faces), process=False)
