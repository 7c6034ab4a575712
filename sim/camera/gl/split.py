"""The defect term in its own pass, drawn only over the pixels near a defect.

On Mesa llvmpipe a fragment shader runs the code behind a false branch, and a loop's body once,
for every pixel, masked: the defect strata (``defect_term``, sim/camera/shaders/defect_strata.glsl)
cost each pixel of a 15 px/mm image about what its flat sub-samples cost, although 93 % of those
pixels are nowhere near a defect and add an exact 0 (docs/camera-gl.md, "Two passes"). Only
what is not rasterised is not run. So, where it pays, an image is drawn twice into the same
float framebuffer:

1. ``PASS_FLAT``: the full-screen triangle, the n x n sub-samples of the flat plate, written raw;
2. ``PASS_DEFECTS``: 4 x 4 pixel blocks (point sprites) covering every pixel whose footprint
   can meet a defect box's image, each pixel once, computing ``defect_term`` as the one-pass shader does and
   added by blending (float32 addition, as the one-pass shader's ``c += defect_term``);

and the engine applies the one-pass shader's final clamp (:func:`clamp_like_shader`) to the
sum on read-back. Pixels outside the rectangles have a defect term of exactly 0 in the one-pass
shader (no defect box's image meets them), so the image is the one-pass image bit for bit
(tests/test_gl_split.py). Golden plates skip the term at compile time (``NO_DEFECTS``).
"""

from __future__ import annotations

import numpy as np

from sim.camera import plate
from sim.camera.scene import Scene

# The defect pass shades whole BLOCK x BLOCK pixel blocks (llvmpipe shades 4 x 4 blocks).
BLOCK = 4
# Below this many pixels one draw is cheaper than two (the second draw and the rectangles'
# numpy cost ~0.1 ms), and at 1 px/mm every pixel is near a defect anyway.
MIN_PIXELS = 4096
# Most of the image covered: one pass.
MAX_SHARE = 0.6
# Margin [px] around a box's projected rectangle: the shader projects its corners in float32.
MARGIN_PX = 1.0


def box_half_mm(scene: Scene) -> tuple[float, float]:
    """The half sizes the shader's ``box_half`` uses for a defect's box [mm]."""
    d = scene.defects
    if d.kind == "crack":
        return 0.5 * plate.CRACK_WIDTH_MM, 0.5 * d.size_mm
    return 0.5 * d.size_mm, 0.5 * d.size_mm


def defect_rects(scene: Scene, size: tuple[int, int]) -> np.ndarray | None:
    """(N, 4) int rectangles (x0, y0, x1, y1) [px, image coordinates, row 0 at the top,
    exclusive ends], one per defect, holding every pixel of the image that meets the projected
    rectangle of that defect's box (widened by MARGIN_PX); None where one pass is the better
    choice (small images, most of the image covered, no defects, or a box not wholly in front
    of the camera)."""
    w, h = size
    if w * h < MIN_PIXELS or scene.defects.kind == "none":
        return None
    centres = scene.defects.centres_mm(scene.plate_mm)
    if len(centres) == 0:
        return None
    hx, hy = box_half_mm(scene)
    offs = np.array([[-hx, -hy], [hx, -hy], [-hx, hy], [hx, hy]])
    pts = np.zeros((len(centres), 4, 3))
    pts[..., :2] = centres[:, None, :] + offs
    cam = plate.camera(scene)
    q = pts - cam.origin_mm
    z = q @ cam.forward
    if not (z > 1e-3 * scene.camera_distance_mm).all():
        return None
    u = cam.width_px / 2 + cam.focal_px * (q @ cam.right) / z
    v = cam.height_px / 2 - cam.focal_px * (q @ cam.up) / z
    rects = np.stack(
        [
            np.clip(np.floor(u.min(axis=1) - MARGIN_PX), 0, w),
            np.clip(np.floor(v.min(axis=1) - MARGIN_PX), 0, h),
            np.clip(np.ceil(u.max(axis=1) + MARGIN_PX), 0, w),
            np.clip(np.ceil(v.max(axis=1) + MARGIN_PX), 0, h),
        ],
        axis=1,
    ).astype(np.int64)
    rects = rects[(rects[:, 2] > rects[:, 0]) & (rects[:, 3] > rects[:, 1])]
    if len(rects) == 0:
        return None
    if _blocks([rects], [(0, 0)], (w, h)).sum() * BLOCK * BLOCK > MAX_SHARE * w * h:
        return None
    return rects


def _blocks(
    rects: list[np.ndarray], origins: list[tuple[int, int]], fb: tuple[int, int]
) -> np.ndarray:
    """(ceil(H / BLOCK), ceil(W / BLOCK)) bool: the framebuffer's blocks that meet a rectangle
    of a tile (its rectangles moved to the tile's origin)."""
    mask = np.zeros((-(-fb[1] // BLOCK), -(-fb[0] // BLOCK)), bool)
    for r, (ox, oy) in zip(rects, origins, strict=True):
        x0 = (r[:, 0] + ox) // BLOCK
        y0 = (r[:, 1] + oy) // BLOCK
        x1 = -(-(r[:, 2] + ox) // BLOCK)
        y1 = -(-(r[:, 3] + oy) // BLOCK)
        for a, b, c, d in zip(x0.tolist(), y0.tolist(), x1.tolist(), y1.tolist(), strict=True):
            mask[b:d, a:c] = True
    return mask


def points(
    rects: list[np.ndarray], origins: list[tuple[int, int]], fb: tuple[int, int]
) -> np.ndarray:
    """(M, 2) float32 framebuffer coordinates of the centres of the BLOCK x BLOCK blocks the
    defect pass shades: one point sprite of BLOCK px each (camera_quads.vert), on the
    framebuffer's block grid (llvmpipe's), so no pixel is covered twice and every block whole
    (two triangles per rectangle would shade the blocks their diagonal cuts twice). A block
    may hold pixels of a neighbouring tile or padding: their defect term is an exact 0."""
    by, bx = np.nonzero(_blocks(rects, origins, fb))
    return np.stack([bx, by], axis=1).astype(np.float32) * BLOCK + BLOCK / 2


def clamp_like_shader(img: np.ndarray) -> np.ndarray:
    """The one-pass shader's last step on a raw sum: NaN and negatives to 0, capped at 1e30."""
    return np.where(img >= 0.0, np.minimum(img, np.float32(1e30)), np.float32(0.0)).astype(
        np.float32
    )
