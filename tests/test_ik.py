"""Batched IK: FK against the NumPy reference and MuJoCo, random reachable targets, the hook
environment's reach fact, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs
from mjx_tamp.errors import ParameterError
from mjx_tamp.geometry import Pose
from mjx_tamp.robot import ik, panda

FK_TOL = 1e-5  # m / matrix entries, float32 JAX against float64 NumPy
CONFIG = ik.IKConfig()  # every test shares this one compile


def random_configs(n: int, seed: int) -> np.ndarray:
    lo, hi = panda.JOINT_LIMITS.T
    return np.random.default_rng(seed).uniform(lo, hi, (n, panda.N_ARM))


@pytest.fixture(scope="module")
def hook():
    return envs.make("hook", "l_stick", seed=0)


def test_fk_matches_numpy_reference_and_mujoco(hook):
    qs = random_configs(64, 0)
    ours = np.asarray(ik.fk(jnp.asarray(qs)))
    ref = np.stack([panda.forward_kinematics_np(q) for q in qs])
    np.testing.assert_allclose(ours, ref, atol=FK_TOL)
    model, data = hook.scene.model, mujoco.MjData(hook.scene.model)
    for q, t in zip(qs[:16], ours[:16], strict=True):
        data.qpos[hook.scene.arm_qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[hook.scene.tcp_site], t[:3, 3], atol=FK_TOL)
        np.testing.assert_allclose(data.site_xmat[hook.scene.tcp_site].reshape(3, 3), t[:3, :3],
                                   atol=FK_TOL)


def test_jacobian_matches_finite_differences():
    q = jnp.asarray(random_configs(1, 3)[0], jnp.float32)
    jac, _ = ik.jacobian(q)
    eps = 1e-3
    for i in range(panda.N_ARM):
        dq = jnp.zeros(7).at[i].set(eps)
        tp, tm = ik.fk(q + dq), ik.fk(q - dq)
        lin = (tp[:3, 3] - tm[:3, 3]) / (2 * eps)
        ang = ik.rotation_error(tm[:3, :3], tp[:3, :3]) / (2 * eps)
        np.testing.assert_allclose(jac[:3, i], lin, atol=2e-3)
        np.testing.assert_allclose(jac[3:, i], ang, atol=2e-3)


def test_no_configuration_puts_the_tcp_beyond_the_span():
    """The proposer skips IK for poses farther than panda.SPAN from the shoulder: sound only if
    no configuration within the joint limits reaches that far (the farthest of 100,000 random
    ones comes within 5 cm of it, so the bound is not loose either)."""
    qs = random_configs(100_000, 5)
    tcp = np.asarray(ik.fk_pose(jnp.asarray(qs, jnp.float32)).pos)
    far = np.linalg.norm(tcp - [0.0, 0.0, panda.SHOULDER_Z], axis=-1).max()
    assert panda.SPAN - 0.05 < far < panda.SPAN


def test_random_reachable_targets_are_solved():
    qs = random_configs(256, 1)
    target = ik.fk_pose(jnp.asarray(qs))
    res = ik.solve_ik(jax.random.PRNGKey(0), target, config=CONFIG)
    ok = np.asarray(res.ok)
    assert ok.mean() >= 0.99, f"solved only {ok.mean():.3f}"
    # what is reported reachable is within tolerance, and within the joint limits
    assert np.all(np.asarray(res.pos_err)[ok] < ik.POS_TOL)
    assert np.all(np.asarray(res.rot_err)[ok] < ik.ROT_TOL)
    tcp = np.asarray(ik.fk(res.q))
    np.testing.assert_array_less(np.linalg.norm(tcp[ok, :3, 3] - np.asarray(target.pos)[ok],
                                                axis=-1), ik.POS_TOL)
    lo, hi = panda.JOINT_LIMITS.T
    q = np.asarray(res.q)
    assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)


def test_seeded_solutions_stay_near_the_seed():
    qs = random_configs(8, 2)
    res = ik.solve_ik(jax.random.PRNGKey(0), ik.fk_pose(jnp.asarray(qs)), q_seed=qs,
                      config=CONFIG)
    assert np.all(np.asarray(res.ok))
    assert np.max(np.abs(np.asarray(res.q) - qs)) < 1e-2


def grasp_targets(pos: np.ndarray) -> Pose:
    """A top-down and a side (approach +x) TCP pose centred at ``pos`` (3,)."""
    top = np.stack([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]], 1)  # columns x, y, z
    side = np.stack([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]], 1)
    return Pose.from_rotation_translation(jnp.asarray(np.stack([top, side])),
                                          jnp.asarray(np.stack([pos, pos])))


def test_hook_target_is_out_of_reach_until_pulled_closer(hook):
    pos, _ = hook.scene.object_pose(np.asarray(hook.state.qpos), "target")
    far = ik.solve_ik(jax.random.PRNGKey(0), grasp_targets(pos), config=CONFIG)
    assert not np.any(np.asarray(far.ok)), "the hook target should be out of reach"
    near = ik.solve_ik(jax.random.PRNGKey(0), grasp_targets(pos - np.array([0.25, 0, 0])),
                       config=CONFIG)
    assert np.all(np.asarray(near.ok)), "25 cm closer the target should be reachable"


def test_top_down_reach_is_what_the_reachable_atom_assumes():
    """panda.REACH: top-down hand poses at table height are found within it, in some heading,
    along several directions, and in none 5 cm beyond it."""
    from scipy.spatial.transform import Rotation

    quats = Rotation.from_euler("xyz", [[np.pi, 0.0, y] for y in np.linspace(0, np.pi, 8,
                                                                            endpoint=False)])
    wxyz = np.roll(quats.as_quat(), 1, axis=1)
    for ang in np.deg2rad([-45.0, 0.0, 45.0]):
        found = []
        for r in (panda.REACH - 0.02, panda.REACH + 0.05):
            pos = np.tile([r * np.cos(ang), r * np.sin(ang), 0.03], (len(wxyz), 1))
            res = ik.solve_ik(jax.random.PRNGKey(0), Pose(jnp.asarray(pos, jnp.float32),
                                                         jnp.asarray(wxyz, jnp.float32)),
                              config=CONFIG)
            found.append(bool(np.asarray(res.ok).any()))
        assert found == [True, False], (np.rad2deg(ang), found)


def test_bad_input_raises():
    with pytest.raises(ParameterError):
        ik.solve_ik(jax.random.PRNGKey(0), Pose(jnp.zeros((0, 3)), jnp.zeros((0, 4))))
    with pytest.raises(ParameterError):
        ik.solve_ik(jax.random.PRNGKey(0), Pose(jnp.zeros(3), jnp.array([1.0, 0, 0, 0])))
    with pytest.raises(ParameterError):
        ik.solve_ik(jax.random.PRNGKey(0), Pose.identity((2,)), q_seed=np.zeros(6))
    with pytest.raises(ParameterError):
        ik.solve_ik(jax.random.PRNGKey(0), Pose(jnp.full((1, 3), jnp.nan),
                                                jnp.array([[1.0, 0, 0, 0]])))
