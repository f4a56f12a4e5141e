"""Every MJCF loads in C MuJoCo and in MJX; the scene builder matches scene.xml."""
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from morpholander_jax.sim import scene


@pytest.mark.parametrize("name", ["crazyflie.xml", "morphogear.xml", "scene.xml"])
def test_model_loads_in_c_and_mjx(name):
    model = mujoco.MjModel.from_xml_path(str(scene.MODELS / name))
    mjx.put_model(model)  # raises on collision pairs or options MJX lacks


def test_masses_and_contacts():
    model = scene.load_model(2)
    ix = scene.SceneIndex.from_model(model)
    np.testing.assert_allclose(model.body_subtreemass[ix.leader_body], 3.0, rtol=1e-6)
    np.testing.assert_allclose(model.body_mass[ix.follower_body], 0.027)
    # Only leader feet, follower feet, pads, base and terrain can touch anything.
    colliding = {model.geom(i).name for i in range(model.ngeom) if model.geom_contype[i] or model.geom_conaffinity[i]}
    expected = {"terrain", "leader/base", "leader/pad0", "leader/pad1"} | {f"leader/leg{k}_foot" for k in range(4)}
    assert colliding == expected | {f"cf{i}/foot{k}" for i in range(2) for k in range(1, 5)}


@pytest.mark.parametrize("n", [1, 2, 4])
def test_scene_for_n_followers(n):
    model = scene.load_model(n)
    ix = scene.SceneIndex.from_model(model)
    assert ix.n_followers == n and ix.follower_act.shape == (n, 4)
    assert model.nu == 12 + 4 * n and model.nq == 7 + 12 + 7 * n
    if n == 2:
        ref = mujoco.MjModel.from_xml_path(str(scene.MODELS / "scene.xml"))
        assert [ref.body(i).name for i in range(ref.nbody)] == [model.body(i).name for i in range(model.nbody)]
        np.testing.assert_allclose(ref.qpos0, model.qpos0)
