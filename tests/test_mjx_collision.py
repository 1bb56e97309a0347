"""The MJX collision model (:func:`mjx_tamp.sim.scene.mjx_collision`): explicit contact pairs with
the native contacts' parameters, the table top a plane for the objects, and the native scene left
as it was. Native MuJoCo only (it simulates ``<pair>`` elements too): nothing here compiles MJX."""

import mujoco
import numpy as np
import pytest

import envs
from mjx_tamp.sim.scene import TABLE_TOP, MjxCollisionOptions, contact_cap, mjx_collision, scene_xml


def _contacts(model, qpos, native_ids=None):
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    out = {}
    for i in range(d.ncon):
        c = d.contact[i]
        g = [int(x) for x in c.geom]
        if native_ids is not None:
            g = [int(native_ids[x]) for x in g]
        out.setdefault(tuple(sorted(g)), []).append(
            (int(c.dim), *np.round(c.friction, 9), *np.round(c.solref, 9),
             *np.round(c.solimp, 9), round(float(c.dist), 9)))
    return {k: sorted(v) for k, v in out.items()}


@pytest.mark.parametrize("env", envs.ALL)
def test_pairs_make_the_native_contacts(env):
    """With the table box and no cap, native MuJoCo finds the same contacts with the same
    parameters in the collision model as in the scene (the initial state: objects resting)."""
    p = envs.make(env, None, 0)
    mc = mjx_collision(p.scene, MjxCollisionOptions(table_plane=False, contact_cap=False))
    want = _contacts(p.scene.model, p.state.qpos)
    assert want and _contacts(mc.model, p.state.qpos, mc.geom_native) == want


@pytest.mark.parametrize("env", envs.ALL)
def test_the_table_plane_supports_what_the_table_box_does(env):
    p = envs.make(env, None, 0)
    mc = p.scene.collision_model()
    table = mujoco.mj_name2id(p.scene.model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert mc.plane_geom >= 0 and mc.geom_native[mc.plane_geom] == table
    assert mc.geom_owner[mc.plane_geom] == p.scene.body_index("table")
    want = _contacts(p.scene.model, p.state.qpos)
    got = _contacts(mc.model, p.state.qpos, mc.geom_native)
    assert got.keys() == want.keys()
    for k in want:  # the same parameters and depths, up to the order of the contact points
        assert sorted(c[:-1] for c in got[k]) == sorted(c[:-1] for c in want[k]), k
        np.testing.assert_allclose(sorted(c[-1] for c in got[k])[:1],
                                   sorted(c[-1] for c in want[k])[:1], atol=1e-6)


def test_the_native_scene_is_untouched():
    p = envs.make("hook", None, 0)
    before = p.scene.xml
    mc = p.scene.collision_model()
    assert p.scene.xml == before == scene_xml(p.scene.spec)
    m = p.scene.model
    assert m.npair == 0 and m.ngeom == mc.model.ngeom - 1
    assert all(m.geom_contype[g] or m.geom_conaffinity[g] for g in (
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("table", "hand_col")))
    assert not mc.model.geom_contype.any() and not mc.model.geom_conaffinity.any()


def test_which_pairs_are_kept():
    p = envs.make("lever", None, 0)
    sc, mc = p.scene, p.scene.collision_model()
    pairs = {frozenset(x) for x in mc.pairs}
    assert len(pairs) == len(mc.pairs) == mc.model.npair
    fixtures = [n for n in (mujoco.mj_id2name(sc.model, mujoco.mjtObj.mjOBJ_GEOM, g)
                            for g in range(sc.model.ngeom))
                if n and n.split("_g")[0] in sc.fixture_names]
    movable = [f"{o}_g0" for o in sc.object_names]
    for o in movable:
        assert frozenset((o, TABLE_TOP)) in pairs and frozenset((o, "table")) not in pairs
        for g in ("hand_col", "left_finger_col", "right_finger_col", *fixtures):
            assert frozenset((o, g)) in pairs
    assert frozenset(movable) in pairs  # the objects against each other
    for pad in ("left_finger_col", "right_finger_col"):
        assert frozenset((pad, "table")) in pairs
    assert frozenset(("hand_col", "table")) not in pairs
    static = {"table", TABLE_TOP, *fixtures}
    assert not [x for x in pairs if x <= static]  # never the world against itself
    cap = int(mc.model.numeric_data[0])
    assert cap == contact_cap(len(movable), 2)
