"""Writes the example objects of docs/objects.md: ``python examples/objects/make_examples.py``.

Each is built here from exact geometry with trimesh (no randomness), so the committed files are
what this script writes:

- ``mug.obj``: a 9.5 cm tall cup, 8 cm across, 4.5 mm wall and 6 mm base, with a D-shaped
  handle. Open at the top, so it is not convex: CoACD splits it into pieces.
- ``t_hook.stl``: a T-shaped pulling tool, a 27.6 cm handle with a 14 cm crossbar, 2.4 cm
  square in section, modelled standing on the end of its handle (crossbar at the top); its
  most stable resting pose is lying flat, which the loader turns to.
- ``rod.obj``: a 30 cm rod, 2.4 cm across, a 48-sided prism standing on one end: convex, but
  of 96 hull vertices, three times what MJX takes, so the loader simplifies it.
- ``hook_tool.toml`` (written by hand, not by this script): a hook of three primitives.

All are in metres, as the loader expects.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def cup(radius: float = 0.04, height: float = 0.095, wall: float = 0.0045, base: float = 0.006,
        sections: int = 32) -> trimesh.Trimesh:
    """The cup's body: its cross-section (radius, height) revolved about z; base at z = 0."""
    inner = radius - wall
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [inner, height],
                        [inner, base], [0.0, base]])
    return trimesh.creation.revolve(profile, sections=sections)


def tube(path: np.ndarray, radius: float, sides: int = 10) -> trimesh.Trimesh:
    """A closed tube of circular section along the polyline ``path`` (n, 3) in the xz plane,
    capped at both ends."""
    n = len(path)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    side = np.array([0.0, 1.0, 0.0])  # normal to the path's plane
    normal = np.cross(tangents, side)
    ang = np.arange(sides) * 2 * np.pi / sides
    rings = (path[:, None, :] + radius * (np.cos(ang)[None, :, None] * normal[:, None, :]
                                          + np.sin(ang)[None, :, None] * side[None, None, :]))
    verts = np.concatenate([rings.reshape(-1, 3), path[[0, -1]]])
    faces = []
    for i in range(n - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces += [[a, b, b + sides], [a, b + sides, a + sides]]
    start, end = n * sides, n * sides + 1
    for j in range(sides):
        faces.append([start, (j + 1) % sides, j])
        faces.append([end, (n - 1) * sides + j, (n - 1) * sides + (j + 1) % sides])
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def mug() -> trimesh.Trimesh:
    """The cup and a D-shaped handle on its +x side, the handle's ends 0.8 mm into the wall
    (the two closed surfaces overlap by about 0.1 % of the volume, so their volumes add)."""
    radius, zc, reach, r_handle = 0.04, 0.05, 0.026, 0.0055
    phi = np.linspace(-np.pi / 2, np.pi / 2, 17)
    arc = np.stack([radius + reach * np.cos(phi), np.zeros_like(phi), zc + reach * np.sin(phi)],
                   -1)
    into = np.array([[radius - 0.0008, 0.0, zc - reach]])
    path = np.concatenate([into, arc, into + [0.0, 0.0, 2 * reach]])
    return trimesh.util.concatenate([cup(radius), tube(path, r_handle)])


def ear_clip(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (index triples, counter-clockwise) of a simple counter-clockwise polygon
    (n, 2)."""
    idx = list(range(len(poly)))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    while len(idx) > 3:
        for k in range(len(idx)):
            i, j, m = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = poly[i], poly[j], poly[m]
            if cross(a, b, c) <= 1e-12:
                continue  # reflex or flat corner
            others = [p for p in idx if p not in (i, j, m)]
            if any(cross(a, b, poly[p]) >= 0 and cross(b, c, poly[p]) >= 0
                   and cross(c, a, poly[p]) >= 0 for p in others):
                continue  # another vertex inside: not an ear
            tris.append((i, j, m))
            idx.pop(k)
            break
    tris.append(tuple(idx))
    return tris


def extrude(poly: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """A prism of the counter-clockwise polygon ``poly`` (n, 2), from z = 0 to ``thickness``."""
    n = len(poly)
    verts = np.concatenate([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, thickness)]])
    faces = [(c, b, a) for a, b, c in ear_clip(poly)]  # bottom, facing -z
    faces += [(a + n, b + n, c + n) for a, b, c in ear_clip(poly)]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    return trimesh.Trimesh(verts, np.array(faces), process=True)


def t_hook() -> trimesh.Trimesh:
    """The T outline (handle along y, crossbar at +y) extruded 2.4 cm, then stood up on the
    handle's end: handle along z, crossbar at the top."""
    w, handle, bar_half, t = 0.012, 0.276, 0.07, 0.024
    poly = np.array([[-w, 0.0], [w, 0.0], [w, handle], [bar_half, handle],
                     [bar_half, handle + 2 * w], [-bar_half, handle + 2 * w],
                     [-bar_half, handle], [-w, handle]])
    mesh = extrude(poly, t)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return mesh


def rod() -> trimesh.Trimesh:
    """A 48-sided prism, 30 cm long and 1.2 cm in radius, along z (standing on an end)."""
    return trimesh.creation.cylinder(radius=0.012, height=0.3, sections=48)


def main() -> None:
    for name, mesh in (("mug.obj", mug()), ("t_hook.stl", t_hook()), ("rod.obj", rod())):
        assert mesh.is_watertight and mesh.volume > 0, name
        path = HERE / name
        mesh.export(path)
        print(f"{path.name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, "
              f"{mesh.volume * 1e6:.1f} cm^3, extents {np.round(mesh.extents, 4)}, "
              f"{path.stat().st_size / 1e3:.1f} kB")


if __name__ == "__main__":
    main()
