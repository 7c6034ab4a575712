"""What the mesh renderer's screen pass is fed (shaders/mesh_screen_frag.glsl): the screen's blur
stack as a 3D float texture (the screen's coverage, blurred alike, in its alpha), the lobe's albedo table, the screen's cell corners and means, its
frame; all computed by :mod:`sim.screen_reflection`, so the shader and the numpy fast method read
the same numbers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim import screen_prefilter as sp
from sim import screen_reflection as sr
from sim.camera.mesh_scene import MeshScene

STACKS_KEPT = 4  # a recipe that alternates pattern phases shows a few images a cycle


@dataclass(frozen=True)
class UniformArray:
    """A uniform array the generic setter cannot infer: ``kind`` "float" or "vec3"."""

    kind: str
    data: np.ndarray


def screen_corners(screen: sr.ScreenSource, grid: int) -> np.ndarray:
    """((grid + 1)^2, 3) corners of the screen's cells in the part frame, row 0 at the top
    (the order of sim.screen_reflection's form factors)."""
    w, h = screen.size_mm
    ex, ey, _ = screen.axes
    xs = (np.arange(grid + 1) / grid - 0.5) * w
    ys = (0.5 - np.arange(grid + 1) / grid) * h
    c = screen.centre + xs[None, :, None] * ex + ys[:, None, None] * ey
    return c.reshape(-1, 3)


@dataclass
class MultisampleTarget:
    """A multisampled framebuffer the screen pass draws into before it is resolved (averaged)
    into the renderer's single-sample target: coverage at silhouettes and creases is sampled
    ``samples`` times a fragment while the shader runs once per pixel and face (llvmpipe: at
    most 4)."""

    fbo: Any
    colour: Any
    depth: Any
    size: tuple[int, int]
    samples: int

    @staticmethod
    def make(gl: Any, width: int, height: int, samples: int) -> MultisampleTarget:
        colour, depth = gl.glGenRenderbuffers(2)
        gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, colour)
        gl.glRenderbufferStorageMultisample(
            gl.GL_RENDERBUFFER, samples, gl.GL_RGBA32F, width, height
        )
        gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, depth)
        gl.glRenderbufferStorageMultisample(
            gl.GL_RENDERBUFFER, samples, gl.GL_DEPTH_COMPONENT32F, width, height
        )
        fbo = gl.glGenFramebuffers(1)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
        gl.glFramebufferRenderbuffer(
            gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_RENDERBUFFER, colour
        )
        gl.glFramebufferRenderbuffer(
            gl.GL_FRAMEBUFFER, gl.GL_DEPTH_ATTACHMENT, gl.GL_RENDERBUFFER, depth
        )
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"multisampled framebuffer incomplete (status 0x{int(status):x})")
        return MultisampleTarget(fbo, colour, depth, (width, height), samples)

    def delete(self, gl: Any) -> None:
        gl.glDeleteFramebuffers(1, [self.fbo])
        gl.glDeleteRenderbuffers(2, [self.colour, self.depth])

    def resolve_into(self, gl: Any, fbo: Any) -> None:
        w, h = self.size
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, fbo)
        gl.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)


class ScreenUploads:
    """The screen's GL state for one renderer: which stack is on the texture unit, and the
    stacks of the last few images (building one costs ~0.3-0.9 s, uploading one ~20 ms)."""

    def __init__(self) -> None:
        self._stacks: dict[str, tuple[sp.ScreenMips, np.ndarray]] = {}
        self._key: str | None = None

    def forget(self) -> None:
        self._key = None

    def stack(self, screen: sr.ScreenSource) -> tuple[sp.ScreenMips, np.ndarray]:
        """The image's blur stack and its cell means (grid^2, 3), built once per image."""
        key = screen.image_hash()
        kept = self._stacks.pop(key, None)
        if kept is None:
            means = sp.grid_means(screen.image, sp.RENDER_GRID).reshape(-1, 3)
            kept = (screen.mips(), means)
        self._stacks[key] = kept  # most recent last
        while len(self._stacks) > STACKS_KEPT:
            self._stacks.pop(next(iter(self._stacks)))
        return kept

    def upload(self, gl: Any, texture: Any, unit: int, screen: sr.ScreenSource) -> None:
        key = screen.image_hash()
        mips, _ = self.stack(screen)
        if key == self._key:
            return
        # rgb: the image's blur stack; alpha: the screen's coverage blurred alike (the taps' own
        # share of the lobe on the screen, which the shader divides out)
        cover = sp.coverage_mips(screen.image.shape[:2]).layers[..., :1]
        data = np.ascontiguousarray(np.concatenate([mips.layers, cover], -1), dtype=np.float32)
        depth, h, w = data.shape[:3]
        gl.glActiveTexture(gl.GL_TEXTURE0 + unit)
        gl.glBindTexture(gl.GL_TEXTURE_3D, texture)
        for pname, value in (
            (gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR),
            (gl.GL_TEXTURE_MAG_FILTER, gl.GL_LINEAR),
            (gl.GL_TEXTURE_WRAP_S, gl.GL_CLAMP_TO_BORDER),
            (gl.GL_TEXTURE_WRAP_T, gl.GL_CLAMP_TO_BORDER),
            (gl.GL_TEXTURE_WRAP_R, gl.GL_CLAMP_TO_EDGE),
        ):
            gl.glTexParameteri(gl.GL_TEXTURE_3D, pname, value)
        gl.glTexParameterfv(gl.GL_TEXTURE_3D, gl.GL_TEXTURE_BORDER_COLOR, [0.0, 0.0, 0.0, 0.0])
        gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 4)
        gl.glTexImage3D(
            gl.GL_TEXTURE_3D, 0, gl.GL_RGBA32F, w, h, depth, 0, gl.GL_RGBA, gl.GL_FLOAT, data
        )
        self._key = key

    @staticmethod
    def defines() -> dict[str, Any]:
        return {
            "SCR_TAPS": sp.MAX_TAPS,
            "SCR_GRID": sp.RENDER_GRID,
            "SCR_BINS": sp.BRDF_TABLE_BINS,
        }

    def uniforms(self, scene: MeshScene, unit: int) -> dict[str, Any]:
        screen = scene.screen
        assert screen is not None
        mips, means = self.stack(screen)
        ex, ey, ez = screen.axes
        m = scene.part.material
        table = sp.brdf_table(m, scene.g, sp.BRDF_TABLE_BINS)
        return {
            "u_scr_pos": screen.centre,
            "u_scr_x": ex,
            "u_scr_y": ey,
            "u_scr_z": ez,
            "u_scr_size": np.asarray(screen.size_mm, np.float64),
            "u_scr_tpm": mips.texels_per_mm(screen.size_mm),
            "u_scr_tex": np.asarray(mips.size, np.float64),
            "u_scr_layers": float(mips.count),
            "u_scr_sigma0": sp.STACK_SIGMA0,
            "u_scr_stack": unit,
            "u_scr_gain": screen.radiance * scene.exposure,
            "u_scr_table": UniformArray("float", table),
            "u_scr_corners": UniformArray("vec3", screen_corners(screen, sp.RENDER_GRID)),
            "u_scr_means": UniformArray("vec3", means),
        }
