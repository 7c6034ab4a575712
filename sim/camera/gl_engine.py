"""The fast camera engine: pyrender on headless EGL with a Cook-Torrance fragment shader.

``GlEngine(quality="standard")`` implements :class:`sim.camera.scene.Engine`. The whole image is
shaded in one fragment shader (sim/camera/shaders/camera.frag): each pixel casts n x n stratified
rays (the quality preset's ``supersample``), meets the planar plate analytically, evaluates the
defect height field and its normals (ray-marching it where parallax matters), and integrates the
pattern over each sub-sample's footprint from a summed-area table (``prefilter``) or samples the
screen through the specular lobe (``lobe_samples``). With ``defect_pitch_mm`` the n x n rays see
the flat plate and each defect near the pixel is added from its own strata at that pitch
(sim/camera/defect_sampling.py describes the split; the shader repeats it). Output is float32 linear radiance x exposure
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
from sim.camera.gl import split
from sim.camera.gl.context import GlContext
from sim.camera.quality import Quality, resolve
from sim.camera.scene import Material, Scene

GeometryTerm = Literal["v-cavity", "smith"]


class GlEngine:
    """Renders :class:`Scene` values on the GPU, or on Mesa llvmpipe where there is none.

    ``quality``: a preset name or :class:`Quality`. ``width_limit``: the widest framebuffer a
    batch may use [px]; ``max_pixels``: the most pixels one draw shades (bounds memory and the
    read-back). ``g``: the geometry term, V-cavity (the paper's) or Smith (Mitsuba's).
    ``march_steps``: most steps of the height-field marches on the parallax path;
    ``march_step_mm``: the shadow march's smallest step is a quarter of it (the numpy
    reference's uniform step is 0.004 mm).
    ``full_path``: force the parallax path on (True) or off (False); None chooses per scene.
    ``split_defects``: draw the defect strata in a second pass over the pixels near a defect
    where that pays (sim/camera/gl/split.py; the same image bit for bit); False: one pass.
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
        split_defects: bool = True,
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
        self.split_defects = bool(split_defects)
        self._ctx = GlContext()
        # per scene: its image size, program variant and defect-pass rectangles (pure functions
        # of the scene and this engine's settings, a few hundred microseconds of numpy per call
        # otherwise)
        self._info: dict[Scene, _Info] = {}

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
        if q.defect_pitch_mm > 0:
            d["DEFECT_PITCH_MM"] = f"{float(q.defect_pitch_mm)!r}"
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
        """Images of ``scenes`` in order. Scenes that need the same program share draws: each
        is a tile of one framebuffer, tiles sized to the largest image of the draw (images of
        similar size are drawn together, so the padding costs little)."""
        out: list[np.ndarray | None] = [None] * len(scenes)
        by_variant: dict[tuple[str, ...], list[int]] = defaultdict(list)
        info = [self._scene_info(s) for s in scenes]
        sizes = [size for size, _, _ in info]
        for i, (_, variant, _) in enumerate(info):
            by_variant[variant].append(i)
        for i, (w, h) in enumerate(sizes):
            if w == 0 or h == 0:
                out[i] = np.zeros((h, w, 3), np.float32)
        for variant, idx in by_variant.items():
            for tile, members in _size_classes(idx, sizes):
                per_draw = self._tiles_per_draw(*tile)
                for start in range(0, len(members), per_draw):
                    chunk = members[start : start + per_draw]
                    images = self._draw_tiles(
                        [scenes[i] for i in chunk],
                        [sizes[i] for i in chunk],
                        tile,
                        variant,
                        [info[i][2] for i in chunk],
                    )
                    for i, img in zip(chunk, images, strict=True):
                        out[i] = img
        return [img for img in out if img is not None]

    def prepare(self, scenes: Sequence[Scene]) -> None:
        """Compile the programs ``scenes`` need and let the driver build its code for them, by
        drawing an 8 x 8 px corner of each (no image is kept): the first render of a program
        variant otherwise pays 0.1-0.5 s on llvmpipe (benchmarks call this before timing)."""
        for scene in scenes:
            size, variant, rects = self._scene_info(scene)
            if min(size) > 0:
                self._draw_tiles([scene], [size], size, variant, [rects], limit=8)

    def _tiles_per_draw(self, w: int, h: int) -> int:
        across = max(1, self.width_limit // w)
        down = max(1, self.max_pixels // (across * w * h))
        return across * down

    def _layout(self, n: int, w: int, h: int) -> tuple[int, int]:
        across = max(1, min(n, self.width_limit // w))
        return across, math.ceil(n / across)

    def _scene_info(self, scene: Scene) -> _Info:
        got = self._info.get(scene)
        if got is None:
            if len(self._info) >= _INFO_CACHE:
                self._info.clear()
            size, variant = plate.image_size(scene), self._variant(scene)
            rects = None
            if self.split_defects and self.quality.defect_pitch_mm > 0:
                rects = split.defect_rects(scene, size)
            if rects is not None:
                variant = (*variant, _SPLIT)
            got = self._info[scene] = (size, variant, rects)
        return got

    def _variant(self, scene: Scene) -> tuple[str, ...]:
        """Compile-time switches of the program a scene needs. Separate programs, not runtime
        branches: llvmpipe pays for code it skips with masked SIMD execution."""
        full = plate.needs_parallax(scene) if self.full_path is None else self.full_path
        v: tuple[str, ...] = ("EMITTER_SCREEN", "BOX_SAT") if scene.emitter == "screen" else ()
        if scene.emitter == "projector" and gp.max_footprint_regions(scene, self.quality) > 0.98:
            v = ("BOX_SAT",)
            # a defect stratum's box is at most the pitch wide (to 0.2 %: the count's ceil and
            # the Jacobian across one pixel): well under a region, its 2 x 2 overlaps are exact
            pitch = self.quality.defect_pitch_mm
            if 0 < pitch * 1.02 <= 0.98 * scene.lighting.rog_mm:
                v = ("BOX_SAT", "STRATA_DIRECT")
        if self.quality.defect_pitch_mm > 0 and scene.defects.kind == "none":
            v = (*v, "NO_DEFECTS")  # the defect term is 0: not compiled (split.py says why)
        return (*v, "FULL_PATH") if full and plate.has_relief(scene.defects) else v

    def _draw_tiles(
        self,
        scenes: list[Scene],
        sizes: list[tuple[int, int]],
        tile: tuple[int, int],
        variant: tuple[str, ...],
        rects: list[np.ndarray | None],
        limit: int | None = None,
    ) -> list[np.ndarray]:
        """The draw(s) of one group of tiles; ``limit``: shade only a limit x limit px corner of
        the framebuffer (:meth:`prepare`)."""
        w, h = tile
        self._ctx.open()
        packed = gp.pack(scenes)
        self._ctx.upload("u_params", packed.params)
        # the pattern tables are uploaded again only when the draw's patterns change
        self._ctx.upload("u_pattern", packed.pattern, key=packed.layers)
        self._ctx.upload("u_sat", packed.sat, key=packed.layers)
        self._ctx.upload("u_positions", packed.positions)
        across, down = self._layout(len(scenes), w, h)
        defines = {**self._defines(), **dict.fromkeys((v for v in variant if v != _SPLIT), 1)}
        ints = {"u_tile": (w, h), "u_tiles_x": across, "u_ntiles": len(scenes)}
        fb_size = (across * w, down * h)
        if limit is not None:
            fb_size = (min(fb_size[0], limit), min(fb_size[1], limit))
        if _SPLIT not in variant:
            fb = self._ctx.draw(self._ctx.program(defines), *fb_size, ints)
        else:
            # the flat sub-samples everywhere, then the defect term where a defect is near
            flat = self._ctx.program({**defines, "PASS_FLAT": 1})
            near = self._ctx.program({**defines, "PASS_DEFECTS": 1}, vertex="camera_quads.vert")
            origins = [(t % across * w, t // across * h) for t in range(len(scenes))]
            pts = split.points([r for r in rects if r is not None], origins, (across * w, down * h))
            fb = self._ctx.draw(flat, *fb_size, ints, overlay=(near, pts))
        images = []
        for t, (iw, ih) in enumerate(sizes):
            ty, tx = divmod(t, across)
            img = fb[ty * h : ty * h + ih, tx * w : tx * w + iw, :3]
            images.append(_finite(split.clamp_like_shader(img) if _SPLIT in variant else img))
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


# Scenes whose size and variant an engine remembers (then it forgets them all and starts again).
_INFO_CACHE = 4096
# A scene's image size, program variant and defect-pass rectangles (None: one pass).
_Info = tuple[tuple[int, int], tuple[str, ...], np.ndarray | None]
# Variant marker (not a shader define): drawn in two passes, PASS_FLAT then PASS_DEFECTS.
_SPLIT = "split"

# Images whose tiles may share a draw: padded to the largest, a tile wastes at most this share
# of its pixels; images up to SMALL_PX pixels always share (there per-draw overhead dominates).
PAD_RATIO = 1.3
SMALL_PX = 64 * 64


def _size_classes(
    idx: list[int], sizes: list[tuple[int, int]]
) -> list[tuple[tuple[int, int], list[int]]]:
    """Groups of scene indices (largest images first) and the tile size each group is drawn
    with: the group's largest width and height. Empty images (0 px) get no draw."""
    order = sorted((i for i in idx if min(sizes[i]) > 0), key=lambda i: -sizes[i][0] * sizes[i][1])
    groups: list[tuple[tuple[int, int], list[int]]] = []
    for i in order:
        w, h = sizes[i]
        if groups:
            (tw, th), members = groups[-1]
            area = tw * th
            if area <= SMALL_PX or area <= PAD_RATIO * w * h:
                groups[-1] = ((max(tw, w), max(th, h)), [*members, i])
                continue
        groups.append(((w, h), [i]))
    return groups


def _finite(img: np.ndarray) -> np.ndarray:
    """Belt and braces behind the shader's own clamp: no NaN/Inf leaves the engine."""
    img = np.ascontiguousarray(img, dtype=np.float32)
    if not np.isfinite(img).all():
        img = np.nan_to_num(img, nan=0.0, posinf=0.0, neginf=0.0)
    return img
