"""Writes the mesh files of the held-out object suite: ``python benchmarks/objects/make_suite.py``.

The suite (``benchmarks/objects/<mechanism>/``) is what ``benchmarks/novel_objects.py`` solves:
objects no training saw, of shapes outside the parameters of each mechanism's training family
(:mod:`envs.families`). Most are object descriptions (``.toml``, written by hand); the meshes
are extrusions and revolutions of exact outlines built here with trimesh (no randomness), so
the committed files are what this script writes. Sizes in metres, modelled lying as they rest
(the loader stands a mesh on its most stable face anyway).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def extrude(outline: np.ndarray, triangles: list[tuple[int, int, int]], height: float
            ) -> trimesh.Trimesh:
    """A prism: the polygon ``outline`` (k, 2), counter-clockwise, split into ``triangles``
    (indices into it), extruded ``height`` along z and centred on z = 0."""
    mesh = trimesh.creation.extrude_triangulation(outline, np.asarray(triangles), height)
    mesh.apply_translation((0.0, 0.0, -height / 2))
    assert mesh.is_watertight and mesh.volume > 0, "outline must be counter-clockwise"
    return mesh


def fan(k: int) -> list[tuple[int, int, int]]:
    """Triangles of a convex k-gon."""
    return [(0, i, i + 1) for i in range(1, k - 1)]


def regular(k: int, radius: float, phase: float = 0.0) -> np.ndarray:
    a = phase + np.arange(k) * 2 * np.pi / k
    return radius * np.stack([np.cos(a), np.sin(a)], -1)


def l_outline(length: float, head: float, width: float) -> tuple[np.ndarray, list]:
    """An L: a handle along x from 0 to ``length``, a head from its far end along +y."""
    w = width
    v = np.array([[0, 0], [length, 0], [length, head], [length - w, head], [length - w, w],
                  [0, w]], float)
    return v - v.mean(0), [(0, 1, 4), (0, 4, 5), (1, 2, 3), (1, 3, 4)]


def y_outline(handle: float, prong: float, width: float, spread: float
              ) -> tuple[np.ndarray, list]:
    """A Y: a handle along x ending in two prongs of length ``prong``, ``spread`` rad off
    the axis on either side."""
    w = width / 2
    c, s = np.cos(spread), np.sin(spread)
    end = np.array([handle, 0.0])
    tip_l = end + prong * np.array([c, s])
    tip_r = end + prong * np.array([c, -s])
    n_l, n_r = np.array([-s, c]) * w, np.array([s, c]) * w  # normals of the prongs
    v = np.array([[0, -w], end + [0, -w], tip_r - n_r, tip_r + n_r, end + [w / s * c, 0],
                  tip_l - n_l, tip_l + n_l, end + [0, w], [0, w]], float)
    tris = [(0, 1, 7), (0, 7, 8), (1, 2, 3), (1, 3, 4), (4, 5, 6), (4, 6, 7), (1, 4, 7)]
    return v - [handle / 2, 0], tris


def tab_outline(body: tuple[float, float], tab: tuple[float, float]) -> tuple[np.ndarray, list]:
    """A rectangle ``body`` (length, width) with a centred handle tab (length, width) off its
    +x end: a paddle, a cutting board."""
    bx, by = body[0] / 2, body[1] / 2
    tx, ty = tab[0], tab[1] / 2
    v = np.array([[-bx, -by], [bx, -by], [bx, -ty], [bx + tx, -ty], [bx + tx, ty], [bx, ty],
                  [bx, by], [-bx, by]], float)
    return v, [(0, 1, 2), (0, 2, 5), (0, 5, 6), (0, 6, 7), (2, 3, 4), (2, 4, 5)]


def cylinder(radius: float, height: float, sections: int = 32) -> trimesh.Trimesh:
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [0.0, height]])
    mesh = trimesh.creation.revolve(profile, sections=sections)
    return mesh.apply_translation((0.0, 0.0, -height / 2))


def main() -> None:
    meshes = {
        "hook/l_bracket.obj": extrude(*l_outline(0.42, 0.06, 0.02), 0.02),
        "hook/y_fork.stl": extrude(*y_outline(0.3, 0.08, 0.018, np.deg2rad(35.0)), 0.02),
        "center_of_mass/triangle_sign.obj": extrude(regular(3, 0.27 / np.sqrt(3)), fan(3),
                                                    0.008),
        "center_of_mass/paddle.obj": extrude(*tab_outline((0.18, 0.14), (0.1, 0.03)), 0.01),
        "edge/hexagon_tile.obj": extrude(regular(6, 0.11), fan(6), 0.01),
        "edge/cutting_board.obj": extrude(*tab_outline((0.3, 0.19), (0.08, 0.04)), 0.012),
        "edge_lever/set_square.obj": extrude(
            np.array([[0.0, 0.0], [0.15, 0.0], [0.0, 0.11]]) - [0.05, 0.11 / 3], fan(3), 0.006),
        "edge_lever/stone_tile.obj": extrude(regular(8, 0.055, np.pi / 8), fan(8), 0.009),
        "poke/tapered_handle.obj": extrude(
            np.array([[-0.14, -0.016], [0.14, -0.007], [0.14, 0.007], [-0.14, 0.016]]), fan(4),
            0.018),
        "lever/big_can.obj": cylinder(0.038, 0.11),
        "lever/hex_weight.obj": extrude(regular(6, 0.032 / np.cos(np.pi / 6), np.pi / 6),
                                        fan(6), 0.03),
        "slope_blocker/tri_prism.obj": extrude(regular(3, 0.032 / np.sqrt(3)), fan(3), 0.28)
        .apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0))),
        "slope_blocker/angle_profile.obj": extrude(
            np.array([[0, 0], [0.03, 0], [0.03, 0.004], [0.004, 0.004], [0.004, 0.03],
                      [0, 0.03]], float) - 0.01,
            [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)], 0.26)
        .apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0))),
    }
    for rel, mesh in meshes.items():
        path = HERE / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        mesh.export(path)
        print(f"wrote {path.relative_to(HERE)}: {len(mesh.vertices)} vertices, "
              f"extents {np.round(mesh.extents, 3)} m")


if __name__ == "__main__":
    main()
