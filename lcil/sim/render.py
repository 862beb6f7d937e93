"""Headless offscreen rendering that reuses one GL context per process.

``mujoco.Renderer`` creates a GL context per model; scenes are rebuilt for every
command, and a fresh EGL context costs 0.4-0.5 s against ~6 ms for the per-model
render context, so the GL context is made once and kept.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

_GL: gl_context.GLContext | None = None


def _shared_gl() -> gl_context.GLContext:
    global _GL
    if _GL is None:
        if gl_context.GLContext is None:
            raise RuntimeError(
                "no OpenGL backend for headless rendering: set MUJOCO_GL=egl (default) or "
                "MUJOCO_GL=osmesa (needs the libosmesa6 package)"
            )
        _GL = gl_context.GLContext(64, 64)
    _GL.make_current()
    return _GL


class OffscreenRenderer:
    """Renders RGB images of one model's camera into numpy arrays."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int):
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(
                f"image {height}x{width} exceeds the model's offscreen buffer "
                f"{model.vis.global_.offheight}x{model.vis.global_.offwidth}"
            )
        self.height, self.width = height, width
        _shared_gl()
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._model = model
        self._buffer = np.empty((height, width, 3), dtype=np.uint8)

    def _update(self, data: mujoco.MjData, camera_id: int) -> None:
        """Make this renderer's buffer current and build the scene camera ``camera_id`` sees."""
        _shared_gl()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL.value, self._scene
        )

    def render(self, data: mujoco.MjData, camera_id: int) -> np.ndarray:
        """A new (height, width, 3) uint8 image, row 0 at the top."""
        self._update(data, camera_id)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._buffer, None, self._rect, self._context)
        return np.flipud(self._buffer).copy()

    def render_depth(self, data: mujoco.MjData, camera_id: int) -> np.ndarray:
        """A new (height, width) float32 image of each pixel's depth along the camera's
        view axis, metres (a depth camera's z image, row 0 at the top)."""
        self._update(data, camera_id)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        buffer = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, buffer, self._rect, self._context)
        # The depth buffer holds OpenGL's [0, 1] window depth; MuJoCo puts the clip planes
        # at znear and zfar times the model's extent.
        extent = self._model.stat.extent
        near, far = self._model.vis.map.znear * extent, self._model.vis.map.zfar * extent
        return np.flipud(near / (1.0 - buffer * (1.0 - near / far))).copy()

    def segment(self, data: mujoco.MjData, camera_id: int) -> np.ndarray:
        """The geom id seen at each pixel, (height, width) int32, -1 where no geom is
        (MuJoCo's segmentation rendering: each geom drawn in a colour encoding its id)."""
        self._update(data, camera_id)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self._rect, self._scene, self._context)
            mujoco.mjr_readPixels(self._buffer, None, self._rect, self._context)
        finally:
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        pixels = np.flipud(self._buffer).astype(np.int64)
        segid = pixels[..., 0] + (pixels[..., 1] << 8) + (pixels[..., 2] << 16)  # 0: background, else segid + 1
        lookup = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)
        for g in self._scene.geoms[: self._scene.ngeom]:
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[g.segid + 1] = g.objid
        return lookup[np.clip(segid, 0, self._scene.ngeom)]

    def close(self) -> None:
        if self._context is not None:
            _shared_gl()
            self._context.free()
            self._context = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL context may already be gone
            pass
