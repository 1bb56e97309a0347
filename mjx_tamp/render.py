"""Offscreen rendering of states to images (MuJoCo's renderer; ``MUJOCO_GL=egl`` headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjx_tamp.errors import MjxTampError
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State


def _camera(lookat=(0.5, 0.0, 0.1), distance=1.7, azimuth=120.0, elevation=-28.0
            ) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


DRAFT_SHADOW = 1024
"""Shadow map size (texels a side) of a draft renderer (MuJoCo's default is 4096, the
scenes' 2048)."""


class Renderer:
    """Renders states of one scene; reuse it for many frames (the GL context is costly).

    ``draft``: no multisampling and a coarser shadow map, for the many frames of a GIF: with
    Mesa's software rasteriser a frame then costs less than half as much, at the price of
    slightly jagged edges."""

    def __init__(self, scene: Scene, width: int = 640, height: int = 480, draft: bool = False,
                 **camera):
        quality = scene.model.vis.quality
        kept = quality.offsamples, quality.shadowsize
        if draft:  # read when the GL context is made: set for it, then put back
            quality.offsamples, quality.shadowsize = 0, DRAFT_SHADOW
        try:
            self._r = mujoco.Renderer(scene.model, height=height, width=width)
        except Exception as exc:  # no GL: say what to install instead of a ctypes traceback
            raise MjxTampError(
                f"offscreen rendering failed ({exc}); install libegl1 and libgl1 and set "
                "MUJOCO_GL=egl (or osmesa with libosmesa6)") from exc
        finally:
            quality.offsamples, quality.shadowsize = kept
        self._scene = scene
        self._data = mujoco.MjData(scene.model)
        self._cam = _camera(**camera)

    def frame(self, state: State) -> np.ndarray:
        """One RGB image (height, width, 3) uint8 of ``state`` (qpos (nq,))."""
        self._data.qpos[:] = np.asarray(state.qpos, dtype=np.float64)
        mujoco.mj_forward(self._scene.model, self._data)
        self._r.update_scene(self._data, self._cam)
        return self._r.render().copy()

    def close(self) -> None:
        self._r.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def save_png(image: np.ndarray, path: str | Path) -> Path:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path


def render_png(scene: Scene, state: State, path: str | Path, **kwargs) -> Path:
    """Renders one state to a PNG file and returns its path."""
    with Renderer(scene, **kwargs) as r:
        return save_png(r.frame(state), path)


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 20) -> Path:
    """Writes RGB ``frames`` (H, W, 3) uint8 as a looping GIF at ``fps``. Each frame gets its
    own 256-colour palette by Pillow's fast octree quantiser: the default median cut took 10 ms
    a frame at 360 x 270, most of a plan GIF's encoding, for no difference a render shows."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ims = [Image.fromarray(np.asarray(f, np.uint8)).quantize(
        256, method=Image.Quantize.FASTOCTREE) for f in frames]
    ims[0].save(path, save_all=True, append_images=ims[1:], duration=round(1000 / fps), loop=0)
    return path


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (H, W, 3) uint8 with ``text`` written in its top-left corner on a dark band."""
    from PIL import Image, ImageDraw, ImageFont

    im = Image.fromarray(np.asarray(image, np.uint8))
    draw = ImageDraw.Draw(im)
    font = ImageFont.load_default(size=max(12, im.height // 22))
    box = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((0, 0, min(im.width, box[2] + 6), box[3] + 4), fill=(20, 20, 20))
    draw.text((6, 4), text, fill=(255, 255, 255), font=font)
    return np.asarray(im)

