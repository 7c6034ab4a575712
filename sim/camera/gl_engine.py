"""The fast camera engine: pyrender on headless EGL with a Cook-Torrance fragment shader.

``GlEngine(quality="standard")`` implements :class:`sim.camera.scene.Engine`. The whole image is
shaded in one fragment shader (sim/camera/shaders/camera.frag): each pixel casts n x n stratified
rays (the quality preset's ``supersample``), meets the planar plate analytically, evaluates the
defect height field and its normals (ray-marching it where parallax matters), and integrates the
pattern over each sub-sample's footprint from a summed-area table (``prefilter``) or samples the
screen through the specular lobe (``lobe_samples``). Output is float32 linear radiance x exposure
read back from an RGBA32F framebuffer. How the shader is installed into pyrender and what it
costs: docs/camera-gl.md.

``render_batch`` tiles many scenes of one image size into one framebuffer and one draw: the
study renders 68,000 small images, where per-call overhead would otherwise dominate.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from sim.camera import plate
from sim.camera.gl import params as gp
from sim.camera.gl.context import GlContext
from sim.camera.quality import Quality, resolve
from sim.camera.scene import Material, Scene

GeometryTerm = Literal["v-cavity", "smith"]


class GlEngine:
    """Renders :class:`Scene` values on the GPU, or on Mesa llvmpipe where there is none.

    ``quality``: a preset name or :class:`Quality`. ``width_limit``: the widest framebuffer a
    batch may use [px]; ``max_pixels``: the most pixels one draw shades (bounds memory and the
    read-back). ``g``: the geometry term, V-cavity (the paper's) or Smith (Mitsuba's).
    ``march_step_mm``, ``march_steps``: step length and most steps of the height-field march on
    the parallax path (the numpy reference's 0.004 mm and 400).
    ``full_path``: force the parallax path on (True) or off (False); None chooses per scene.
    Construction does no GL work; the context opens on the first render, ``close()`` frees it.
    """

    def __init__(
        self,
        quality: str | Quality = "standard",
        width_limit: int = 4096,
        max_pixels: int = 1 << 22,
        g: GeometryTerm = "v-cavity",
        march_steps: int = 400,
        march_step_mm: float = 0.004,
        full_path: bool | None = None,
    ) -> None:
        if g not in ("v-cavity", "smith"):
            raise ValueError(f"geometry term must be 'v-cavity' or 'smith', got {g!r}")
        if width_limit < 1 or max_pixels < 1 or march_steps < 8 or not march_step_mm > 0:
            raise ValueError(
                "need width_limit, max_pixels >= 1, march_steps >= 8, march_step_mm > 0"
            )
        self.quality = resolve(quality)
        self.width_limit = int(width_limit)
        self.max_pixels = int(max_pixels)
        self.g = g
        self.march_steps = int(march_steps)
        self.march_step_mm = float(march_step_mm)
        self.full_path = full_path
        self._ctx = GlContext()

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> GlEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free the GL context; a later render opens a new one."""
        self._ctx.close()

    @property
    def context(self) -> GlContext:
        return self._ctx

    def _defines(self, probe: bool = False) -> dict[str, Any]:
        q = self.quality
        d: dict[str, Any] = {
            "SS_N": q.supersample,
            "LOBE_N": q.lobe_samples,
            "MARCH_STEPS": self.march_steps,
            "MARCH_STEP_MM": f"{self.march_step_mm!r}",
        }
        if q.prefilter:
            d["PREFILTER_ON"] = 1
        if self.g == "smith":
            d["G_SMITH"] = 1
        if probe:
            d["BRDF_PROBE"] = 1
        return d

    # ------------------------------------------------------------------ rendering

    def render(self, scene: Scene) -> np.ndarray:
        """Float32 (H, W, 3) radiance x exposure of one scene."""
        return self.render_batch([scene])[0]

    def render_batch(self, scenes: Sequence[Scene]) -> list[np.ndarray]:
        """Images of ``scenes`` in order; scenes of one image size share framebuffers and draws."""
        out: list[np.ndarray | None] = [None] * len(scenes)
        groups: dict[tuple[int, int, tuple[str, ...]], list[int]] = defaultdict(list)
        for i, s in enumerate(scenes):
            groups[(*plate.image_size(s), self._variant(s))].append(i)
        for (w, h, variant), idx in groups.items():
            if w == 0 or h == 0:
                for i in idx:
                    out[i] = np.zeros((h, w, 3), np.float32)
                continue
            per_draw = self._tiles_per_draw(w, h)
            for start in range(0, len(idx), per_draw):
                chunk = idx[start : start + per_draw]
                images = self._draw_tiles([scenes[i] for i in chunk], w, h, variant)
                for i, img in zip(chunk, images, strict=True):
                    out[i] = img
        return [img for img in out if img is not None]

    def _tiles_per_draw(self, w: int, h: int) -> int:
        across = max(1, self.width_limit // w)
        down = max(1, self.max_pixels // (across * w * h))
        return across * down

    def _layout(self, n: int, w: int, h: int) -> tuple[int, int]:
        across = max(1, min(n, self.width_limit // w))
        return across, math.ceil(n / across)

    def _variant(self, scene: Scene) -> tuple[str, ...]:
        """Compile-time switches of the program a scene needs. Separate programs, not runtime
        branches: llvmpipe pays for code it skips with masked SIMD execution."""
        full = plate.needs_parallax(scene) if self.full_path is None else self.full_path
        v = ("EMITTER_SCREEN",) if scene.emitter == "screen" else ()
        return (*v, "FULL_PATH") if full and plate.has_relief(scene.defects) else v

    def _draw_tiles(
        self, scenes: list[Scene], w: int, h: int, variant: tuple[str, ...]
    ) -> list[np.ndarray]:
        self._ctx.open()
        packed = gp.pack(scenes)
        self._ctx.upload("u_params", packed.params)
        self._ctx.upload("u_pattern", packed.pattern)
        self._ctx.upload("u_sat", packed.sat)
        self._ctx.upload("u_positions", packed.positions)
        across, down = self._layout(len(scenes), w, h)
        program = self._ctx.program({**self._defines(), **dict.fromkeys(variant, 1)})
        fb = self._ctx.draw(
            program,
            across * w,
            down * h,
            {"u_tile": (w, h), "u_tiles_x": across, "u_ntiles": len(scenes)},
        )
        images = []
        for t in range(len(scenes)):
            ty, tx = divmod(t, across)
            tile = fb[ty * h : (ty + 1) * h, tx * w : (tx + 1) * w, :3]
            images.append(_finite(tile))
        return images

    # ------------------------------------------------------------------ BRDF probe (tests)

    def brdf(
        self, normal: np.ndarray, to_light: np.ndarray, to_view: np.ndarray, material: Material
    ) -> np.ndarray:
        """The shader's f(N, L, V) [1/sr] for arrays of unit vectors (..., 3), evaluated
        on the GL device pixel by pixel: what tests compare with ``sim.optics.cook_torrance``."""
        n = np.broadcast_arrays(normal, to_light, to_view)
        shape = n[0].shape[:-1]
        vecs = np.stack([a.reshape(-1, 3) for a in n], axis=1)  # (P, 3 vectors, 3)
        count = vecs.shape[0]
        w = min(count, 1024)
        h = math.ceil(count / w)
        probe = np.zeros((h * w, 3, 4), np.float32)
        probe[:count, :, :3] = vecs
        probe = probe.reshape(h, 3 * w, 4)
        prm = np.zeros((1, gp.N_TEXELS, 4), np.float32)
        prm[0, 5] = [material.n, material.k, material.m, material.s]
        prm[0, 6] = [material.albedo, material.defect_albedo, 0, 0]
        self._ctx.open()
        self._ctx.upload("u_params", prm)
        self._ctx.upload("u_probe", probe)
        program = self._ctx.program(self._defines(probe=True))
        fb = self._ctx.draw(program, w, h, {"u_tile": (w, h), "u_tiles_x": 1, "u_ntiles": 1})
        return fb[..., 0].reshape(-1)[:count].reshape(shape)


def _finite(img: np.ndarray) -> np.ndarray:
    """Belt and braces behind the shader's own clamp: no NaN/Inf leaves the engine."""
    img = np.ascontiguousarray(img, dtype=np.float32)
    if not np.isfinite(img).all():
        img = np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0)
    return img
