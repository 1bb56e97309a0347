"""Scene building, name resolution, the arm model and its controllers in native MuJoCo."""

import dataclasses

import mujoco
import numpy as np
import pytest

import envs
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Shape, box
from mjx_tamp.robot import HOME, JOINT_LIMITS, forward_kinematics_np
from mjx_tamp.sim import GRIPPER, Placed, SceneSpec, SimOptions, build_scene


@pytest.fixture(scope="module")
def hook():
    return envs.make("hook", "l_stick", 0)


def test_names_resolve_to_ids(hook):
    scene = hook.scene
    assert scene.object_names == ("l_stick", "target")
    assert scene.body_names[0] == "table" and scene.body_names[-1] == GRIPPER
    for i, name in enumerate(scene.object_names):
        adr = scene.object_qpos_adr[i]
        body = scene.object_body_id[i]
        assert mujoco.mj_id2name(scene.model, mujoco.mjtObj.mjOBJ_BODY, body) == name
        assert scene.model.jnt_qposadr[scene.model.body_jntadr[body]] == adr
    owners = {scene.body_names[o] for o in scene.geom_owner if o >= 0}
    assert owners == set(scene.body_names)
    with pytest.raises(UnknownNameError, match="allowed: l_stick, target"):
        scene.object_index("teapot")


def test_collision_filter_keeps_only_pairs_that_can_touch(hook):
    m = hook.scene.model
    arm = [g for g in range(m.ngeom) if hook.scene.geom_owner[g] < 0 and m.geom_contype[g]]
    assert arm, "the arm links should have collision geoms"
    # an arm link collides with nothing during rollouts; world geoms never with each other
    for g in arm:
        assert not any(m.geom_contype[g] & m.geom_conaffinity[h] or
                       m.geom_contype[h] & m.geom_conaffinity[g] for h in range(m.ngeom))
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert not m.geom_contype[table] & m.geom_conaffinity[table]


def test_arm_collides_option_enables_link_contacts(hook):
    spec = dataclasses.replace(hook.scene.spec, arm_collides=True)
    m = build_scene(spec).model
    link = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "link4_col")
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert m.geom_conaffinity[link] & m.geom_contype[table]


def test_forward_kinematics_matches_mujoco(hook):
    scene = hook.scene
    data = mujoco.MjData(scene.model)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
        data.qpos[scene.arm_qpos_adr] = q
        mujoco.mj_kinematics(scene.model, data)
        want = forward_kinematics_np(q, scene.spec.robot_base)
        np.testing.assert_allclose(data.site_xpos[scene.tcp_site], want[:3, 3], atol=1e-8)
        np.testing.assert_allclose(data.site_xmat[scene.tcp_site].reshape(3, 3), want[:3, :3],
                                   atol=1e-8)


def test_position_servos_reach_and_hold_a_target(hook):
    scene = hook.scene
    data = mujoco.MjData(scene.model)
    data.qpos[:] = hook.state.qpos
    target = HOME + np.array([0.3, 0.2, -0.2, 0.3, 0.2, -0.3, 0.4])
    data.ctrl[:7] = target
    data.ctrl[7:] = 0.04
    for _ in range(int(1.5 / scene.model.opt.timestep)):
        mujoco.mj_step(scene.model, data)
    np.testing.assert_allclose(data.qpos[scene.arm_qpos_adr], target, atol=2e-3)


def test_bad_specs_are_refused():
    shape = Shape("c", (box((0.02, 0.02, 0.02)),), mass=0.1)
    with pytest.raises(ConfigError, match="unique"):
        SceneSpec(objects=(Placed("a", shape, (0.5, 0, 0.02)), Placed("a", shape, (0.6, 0, 0.02))))
    with pytest.raises(ConfigError, match="identifiers other than"):
        SceneSpec(objects=(Placed("table", shape, (0.5, 0, 0.02)),))
    with pytest.raises(ConfigError, match="timestep"):
        SimOptions(timestep=0.5)
    with pytest.raises(ConfigError, match="integrator"):
        SimOptions(integrator="rk4")
    stiff = Shape("s", (box((0.1, 0.1, 0.0015)),), mass=0.1, contact_timeconst=0.004)
    with pytest.raises(ConfigError, match="twice the timestep"):
        SceneSpec(objects=(Placed("s", stiff, (0.5, 0, 0.0015)),))


def test_a_shapes_own_contact_timeconst_outweighs_the_default():
    stiff = Shape("s", (box((0.1, 0.1, 0.0015)),), mass=0.1, contact_timeconst=0.01)
    plain = Shape("p", (box((0.02, 0.02, 0.02)),), mass=0.1)
    scene = build_scene(SceneSpec(objects=(Placed("s", stiff, (0.5, 0, 0.0015)),
                                           Placed("p", plain, (0.5, 0.3, 0.02)))))
    m = scene.model
    s_geom, p_geom = m.geom("s_g0").id, m.geom("p_g0").id
    np.testing.assert_allclose(m.geom_solref[s_geom], [0.01, 1.0])
    np.testing.assert_allclose(m.geom_solref[p_geom], [0.02, 1.0])  # MuJoCo's default
    mix = m.geom_solmix[s_geom] / (m.geom_solmix[s_geom] + m.geom_solmix[p_geom])
    assert mix > 0.99  # in a contact with the plain box, the stiff one's solref is used
