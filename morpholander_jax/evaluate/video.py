"""A GIF of one recorded trial from MuJoCo's offscreen renderer (needs an OpenGL context: the
CLI selects EGL unless MUJOCO_GL is set). Without one, `render_gif` says why and writes nothing."""
from __future__ import annotations

import copy
import pathlib

import mujoco
import numpy as np

from morpholander_jax.sim import terrain


def gl_problem() -> str | None:
    """None if an offscreen context can be made here, else the reason."""
    tiny = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    try:
        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        mujoco.MjrContext(tiny, mujoco.mjtFontScale.mjFONTSCALE_100).free()  # fails where no GL library loaded
        ctx.free()
    except Exception as e:  # the GL backends raise many types (ImportError, RuntimeError, FatalError, ...)
        return f"no OpenGL context for offscreen rendering ({type(e).__name__}: {e})"
    return None


def render_gif(mj_model: mujoco.MjModel, hfield_id: int, heights: np.ndarray | None, qpos: np.ndarray, dt: float,
               path: pathlib.Path, points: np.ndarray, fps: int = 25, size: tuple[int, int] = (480, 360)
               ) -> str | None:
    """Render qpos [T, nq] (one pose per policy step dt) to `path`, the camera framing `points`
    [N, 3] (e.g. pads and follower starts); returns None, or why it skipped."""
    problem = gl_problem()
    if problem:
        return problem
    from PIL import Image

    model = copy.deepcopy(mj_model)
    if heights is not None:  # the trial's terrain, before the renderer uploads the hfield
        adr, n = model.hfield_adr[hfield_id], heights.size
        model.hfield_data[adr:adr + n] = np.asarray(terrain.to_hfield_data(heights, model.hfield_size[hfield_id, 2]))
    w, h = size
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, w)
    model.vis.global_.offheight = max(model.vis.global_.offheight, h)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = points.mean(axis=0)
    spread = float(np.max(np.linalg.norm(points - points.mean(axis=0), axis=-1)))
    cam.distance, cam.elevation, cam.azimuth = 1.0 + 2.5 * spread, -30.0, 120.0
    stride = max(1, round(1.0 / (fps * dt)))
    frames = []
    with mujoco.Renderer(model, h, w) as renderer:
        for q in qpos[::stride]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(Image.fromarray(renderer.render()))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.gif")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=round(1000 * stride * dt), loop=0)
    tmp.replace(path)
    return None
