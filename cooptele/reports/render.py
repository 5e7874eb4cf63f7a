"""A flown run as a video: MuJoCo's offscreen renderer (``mujoco.Renderer``, EGL headless)
draws the team, object, tools, obstacles, ground and target sphere at each frame's recorded
pose, with the reference path, each vehicle's allocated force and (mission) the operator's
feedback force as arrows; written as MP4 (imageio-ffmpeg) or GIF.

Poses come from ``trajectory.npz``: the object's position and roll-pitch-yaw, each
vehicle's attitude; the ball joints' angles are what turns the mounted vehicle into its
recorded attitude. Nothing is simulated here: the frames replay the recorded flight.
"""

from __future__ import annotations

import ctypes.util
import glob
import os
from pathlib import Path

import mujoco
import numpy as np

from cooptele.model import mjcf
from cooptele.model.geometry import grasp_from_config

SYSTEM_PACKAGES = ("libegl1", "libgl1-mesa-dri", "libegl-mesa0")  # Debian: EGL and Mesa's software GL
INSTALL = "apt-get install -y --no-install-recommends " + " ".join(SYSTEM_PACKAGES) + " (or make system-deps)"
FORCE_SCALE = 0.04  # m of arrow per N
CAMERAS = ("follow", "fig5")


def missing_system_deps() -> list[str]:
    """The Debian packages of SYSTEM_PACKAGES whose files this machine lacks (an NVIDIA
    EGL driver stands in for Mesa's)."""
    vendors = glob.glob("/usr/share/glvnd/egl_vendor.d/*.json") + glob.glob("/etc/glvnd/egl_vendor.d/*.json")
    nvidia = any("nvidia" in Path(v).name for v in vendors)
    missing = []
    if ctypes.util.find_library("EGL") is None:
        missing.append("libegl1")
    if not nvidia and not glob.glob("/usr/lib/*/dri/*swrast_dri.so") + glob.glob("/usr/lib/*/libgallium*.so"):
        missing.append("libgl1-mesa-dri")
    if not nvidia and not any("mesa" in Path(v).name for v in vendors):
        missing.append("libegl-mesa0")
    return missing


def gl_problem() -> str | None:
    """One line saying why offscreen rendering cannot work here, or None."""
    missing = missing_system_deps()
    if missing:
        return f"offscreen rendering needs {' '.join(missing)} (EGL): {INSTALL}"
    backend = os.environ.get("MUJOCO_GL", "")
    if backend.lower() not in ("egl", "osmesa", "glx", "glfw") and not os.environ.get("DISPLAY"):
        return (f"MUJOCO_GL={backend!r} and no display: set MUJOCO_GL=egl before Python starts "
                "(cooptele sets it itself when EGL is installed)")
    return None


def _scene_mjcf(cfg, offsets, size: tuple[int, int]) -> str:
    """The team's MJCF (true contacts, tools mounted as planned) with the environment added."""
    n = cfg.vehicles.count
    xml = mjcf.build_mjcf(cfg, grasp_from_config(cfg, offsets=np.asarray(offsets)),
                          grasp_from_config(cfg, offsets=np.zeros((n, 2))))
    env = cfg.environment
    v = lambda a: " ".join(f"{float(x):.6g}" for x in a)  # noqa: E731
    world = [f'<geom name="ground" type="plane" pos="0 0 {env.ground_z:.6g}" size="40 40 0.1" material="grid"/>',
             f'<geom name="target" type="sphere" pos="{v(env.target)}" size="{env.completion_radius:.6g}" '
             'rgba="0.1 0.8 0.2 0.6"/>']
    for k, b in enumerate(env.boxes):
        world.append(f'<geom name="obstacle{k}" type="box" pos="{v(b.center)}" size="{v(np.asarray(b.size) / 2)}" '
                     'rgba="0.75 0.75 0.8 0.55"/>')
    assets = ('<asset><texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.85 0.85 0.85" '
              'rgb2="0.7 0.7 0.72"/><material name="grid" texture="grid" texrepeat="40 40"/>'
              '<texture type="skybox" builtin="gradient" rgb1="0.75 0.85 1" rgb2="1 1 1" width="64" height="64"/>'
              '</asset>')
    vis = (f'<visual><global offwidth="{size[0]}" offheight="{size[1]}"/><quality shadowsize="0"/>'
           '<headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/></visual>')
    xml = xml.replace("<worldbody>", assets + vis + "<worldbody>" + "".join(world), 1)
    return xml


def _rot(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _quat(r) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q


def _pose(model, data, log, k: int, n: int) -> None:
    """Set the frame-k pose: the object's free joint, then each ball joint so that vehicle i
    has its recorded attitude."""
    data.qpos[:] = 0.0
    data.qpos[:3] = log["p"][k]
    data.qpos[3:7] = _quat(_rot(log["rpy"][k]))
    for i in range(n):
        data.qpos[7 + 4 * i] = 1.0
    mujoco.mj_kinematics(model, data)
    for i in range(n):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"vehicle{i}")
        base = data.xmat[b].reshape(3, 3)  # the vehicle's attitude with its joint at rest
        data.qpos[7 + 4 * i: 11 + 4 * i] = _quat(base.T @ _rot(log["vehicle_rpy"][k, i]))
    mujoco.mj_kinematics(model, data)


def _add(scene, kind, size, pos, mat, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.asarray(mat, float).ravel(),
                        np.asarray(rgba, np.float32))
    scene.ngeom += 1


def _segment(scene, kind, width, a, b, rgba) -> None:
    if scene.ngeom >= scene.maxgeom or np.linalg.norm(np.asarray(b) - np.asarray(a)) < 1e-6:
        return
    _add(scene, kind, np.zeros(3), np.zeros(3), np.eye(3), rgba)
    mujoco.mjv_connector(scene.geoms[scene.ngeom - 1], kind, width, np.asarray(a, float), np.asarray(b, float))


def frames(cfg, log: dict, offsets, *, width: int = 640, height: int = 480, fps: float = 25.0,
           camera: str = "follow", seconds: float | None = None):
    """Yield (t, RGB frame (height, width, 3) uint8) of a recorded flight."""
    n = cfg.vehicles.count
    model = mujoco.MjModel.from_xml_string(_scene_mjcf(cfg, offsets, (width, height)))
    data = mujoco.MjData(model)
    t = np.asarray(log["t"])
    active = np.asarray(log["h_active"]).astype(bool) if "h_active" in log else np.ones(len(t), bool)
    last = int(np.nonzero(active)[0].max()) if active.any() else len(t) - 1
    t_end = t[last] if seconds is None else min(t[last], t[0] + seconds)
    ks = np.searchsorted(t, np.arange(t[0], t_end + 1e-9, 1.0 / fps)).clip(0, last)
    path = np.asarray(log["p_d"])[: last + 1: max(1, (last + 1) // 200)]
    feedback = np.asarray(log["h_f_c"]) if "h_f_c" in log else None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    if camera == "fig5":  # the operator's fixed camera of the scenario (Sec. IV, Fig. 5)
        eye = np.asarray(cfg.environment.camera, float)
        look = (np.asarray(cfg.environment.start) + np.asarray(cfg.environment.target)) / 2
        d = look - eye
        cam.lookat[:] = look
        cam.distance = float(np.linalg.norm(d))
        cam.azimuth = float(np.degrees(np.arctan2(d[1], d[0])))
        cam.elevation = float(np.degrees(np.arcsin(d[2] / np.linalg.norm(d))))
    else:
        cam.distance, cam.azimuth, cam.elevation = 3.2, -60.0, -25.0
    opt = mujoco.MjvOption()
    with mujoco.Renderer(model, height, width, max_geom=2000) as renderer:
        for k in ks:
            _pose(model, data, log, int(k), n)
            if camera == "follow":
                cam.lookat[:] = data.xpos[1]
            renderer.update_scene(data, cam, opt)
            scene = renderer.scene
            for a, b in zip(path[:-1], path[1:]):
                _segment(scene, mujoco.mjtGeom.mjGEOM_LINE, 3.0, a, b, (0.1, 0.4, 1.0, 1.0))
            for i in range(n):
                b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"vehicle{i}")
                p = data.xpos[b]
                _segment(scene, mujoco.mjtGeom.mjGEOM_ARROW, 0.015, p, p + FORCE_SCALE * np.asarray(log["f_alloc"][k, i]),
                         (0.95, 0.35, 0.05, 1.0))
            if feedback is not None:  # the operator's feedback force f_c, drawn at the object
                p = data.xpos[1]
                _segment(scene, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, p, p + 10 * FORCE_SCALE * feedback[k],
                         (0.8, 0.1, 0.8, 1.0))
            yield float(t[k]), renderer.render().copy()


def write_video(path: Path, images, fps: float) -> Path:
    """MP4 (H.264, through the ffmpeg that imageio-ffmpeg ships) or GIF, by the suffix."""
    import warnings

    import imageio.v2 as imageio

    path = Path(path)
    # ffmpeg is started by fork + exec at once: JAX's threads hold no lock the child needs
    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
    if path.suffix == ".gif":
        imageio.mimsave(path, list(images), duration=1000.0 / fps, loop=0)
        return path
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=2,
                            ffmpeg_log_level="error") as w:
        for im in images:
            w.append_data(im)
    return path


def render_run(run, out: Path, *, width: int = 640, height: int = 480, fps: float = 25.0, camera: str = "follow",
               seconds: float | None = None) -> tuple[Path, int]:
    """Render a fly or mission run (``load_run``) to ``out`` (.mp4 or .gif); (path, frames)."""
    offsets = run.metrics.get("contact_offsets_m") or np.zeros((run.config.vehicles.count, 2))
    count = [0]

    def images():
        for _, im in frames(run.config, run.trajectory, offsets, width=width, height=height, fps=fps,
                            camera=camera, seconds=seconds):
            count[0] += 1
            yield im

    write_video(out, images(), fps)
    return Path(out), count[0]
