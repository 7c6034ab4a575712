"""The defect term drawn in its own pass over the pixels near a defect (sim/camera/gl/split.py),
and golden plates without it compiled: the same images, bit for bit, as the one-pass shader."""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera import defect_sampling as ds
from sim.camera import plate
from sim.camera.gl import split
from sim.camera.gl_engine import GlEngine
from sim.camera.quality import Quality
from sim.camera.scene import DIELECTRIC, Defects, Lighting, Scene

LIT = Lighting("interlaced-xy", 0.3, 40)
SCENES = [
    Scene(view_deg=30, light_deg=60, px_per_mm=15.0, defects=Defects("crater"), lighting=LIT),
    Scene(view_deg=30, light_deg=30, px_per_mm=12.0, defects=Defects("crack"), lighting=LIT),
    Scene(view_deg=20, light_deg=40, px_per_mm=10.0, defects=Defects("colour"), lighting=LIT),
    Scene(view_deg=30, light_deg=60, px_per_mm=15.0, defects=Defects("none"), lighting=LIT),
    Scene(material=DIELECTRIC, view_deg=70, light_deg=20, px_per_mm=10.0,
          defects=Defects("crater"), lighting=Lighting("linear-x", 0.1, 10)),
    Scene(view_deg=10, light_deg=10, px_per_mm=8.0, lighting=LIT,
          defects=Defects("crater", positions_mm=((0.3, -1.0), (2.5, 2.5), (2.9, 2.6)))),
    Scene(view_deg=30, light_deg=30, px_per_mm=6.0, emitter="screen", defects=Defects("crater"),
          lighting=LIT),
]  # fmt: skip
CHEAP = {"g": "smith", "full_path": False}


def _same(a: np.ndarray, b: np.ndarray, exact: bool) -> bool:
    return np.array_equal(a, b) if exact else np.allclose(a, b, rtol=1e-6, atol=0.0)


def _on_llvmpipe(eng: GlEngine) -> bool:
    """Bit for bit on Mesa llvmpipe (this machine), which adds as written; a GPU's compiler may
    fuse the one-pass shader's last multiply and add (1 ulp), so there 1e-6 relative."""
    from sim.camera.gl import context as gl_context

    eng.context._make_current()
    return b"llvmpipe" in gl_context.gl.glGetString(gl_context.gl.GL_RENDERER)


@pytest.mark.parametrize(
    "quality", ["draft", Quality("s1-d01", 1, True, 16, defect_pitch_mm=0.01)], ids=str
)
def test_two_passes_give_the_one_pass_image_bit_for_bit(quality: str | Quality) -> None:
    with GlEngine(quality, split_defects=False) as one, GlEngine(quality) as two:
        for kw in ({}, CHEAP):
            one.g = two.g = kw.get("g", "v-cavity")  # type: ignore[assignment]
            one.full_path = two.full_path = kw.get("full_path")  # type: ignore[assignment]
            one._info.clear()
            two._info.clear()
            for scene in SCENES:
                a, b = one.render(scene), two.render(scene)
                assert a.dtype == b.dtype and a.shape == b.shape
                assert _same(a, b, _on_llvmpipe(two)), scene
            # a batch: tiles that do not start on the 4 x 4 block grid share blocks
            for a, b in zip(one.render_batch(SCENES), two.render_batch(SCENES), strict=True):
                assert _same(a, b, _on_llvmpipe(two))
        variants = [two._scene_info(s)[1] for s in SCENES]
    assert sum("split" in v for v in variants) >= 5  # the two-pass path was taken
    assert "NO_DEFECTS" in variants[3]


def test_the_rectangles_hold_every_pixel_the_strata_touch() -> None:
    for scene in SCENES[:3] + SCENES[4:6]:
        rects = split.defect_rects(scene, plate.image_size(scene))
        assert rects is not None
        st = ds.strata(scene, 2, 0.05)
        inside = np.zeros(len(st), bool)
        for x0, y0, x1, y1 in rects:
            inside |= (st.col >= x0) & (st.col < x1) & (st.row >= y0) & (st.row < y1)
        assert inside.all()


def test_small_images_and_golden_plates_take_one_pass() -> None:
    small = SCENES[0].with_(px_per_mm=1.0)
    assert split.defect_rects(small, plate.image_size(small)) is None
    assert split.defect_rects(SCENES[3], plate.image_size(SCENES[3])) is None


def test_points_cover_each_block_once_on_the_framebuffer_grid() -> None:
    rects = [np.array([[0, 0, 5, 5], [3, 3, 9, 6]]), np.array([[1, 1, 2, 2]])]
    pts = split.points(rects, [(0, 0), (10, 0)], (20, 8))
    assert len(np.unique(pts, axis=0)) == len(pts)
    # blocks (x, y) 0-2 x 0-1 from the first tile, (2, 0) again from the second at x = 10
    assert {tuple(p) for p in pts.tolist()} == {(2, 2), (6, 2), (10, 2), (2, 6), (6, 6), (10, 6)}
