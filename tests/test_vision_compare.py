import cv2
import numpy as np
import pytest

from cell.vision import compare as cmp
from cell.vision.register import register
from cell.vision.variation import ThresholdModel, VariationModel, teach


def textured(shape=(300, 320), seed=0):
    """A smooth pattern-like texture (blurred noise), uint8 RGB."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(0, 255, (shape[0] // 6 + 2, shape[1] // 6 + 2, 3)).astype(np.float32)
    big = cv2.resize(base, (shape[1] + 12, shape[0] + 12), interpolation=cv2.INTER_CUBIC)
    return np.clip(big, 0, 255)


def shifted(img, dx, dy, noise=0.0, seed=1):
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    out = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR)
    out = out[6:-6, 6:-6]
    if noise:
        out = out + np.random.default_rng(seed).normal(0, noise, out.shape)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def scene():
    tex = textured()
    goods = [shifted(tex, 0, 0, noise=1.5, seed=s) for s in range(6)]
    return tex, teach(goods, ThresholdModel())


def test_registration_finds_subpixel_shift(scene):
    tex, model = scene
    img = shifted(tex, 2.3, -1.6, noise=1.0)
    reg = register(model.mean, img)
    assert reg.dx_px == pytest.approx(2.3, abs=0.15)
    assert reg.dy_px == pytest.approx(-1.6, abs=0.15)
    assert reg.quality > 0.3


def test_good_part_is_clean_and_defect_is_found(scene):
    tex, model = scene
    assert not cmp.compare(model, shifted(tex, 1.2, 0.7, noise=1.5, seed=9)).defective
    bad = shifted(tex, 1.2, 0.7, noise=1.5, seed=9)
    bad[140:146, 200:206] = np.clip(bad[140:146, 200:206].astype(int) + 80, 0, 255).astype(np.uint8)
    bad[60:65, 60:65] = 0
    result = cmp.compare(model, bad)
    assert result.defective
    polarities = sorted(b.polarity for b in result.blobs)
    assert polarities == ["bright", "dark"]
    bright = next(b for b in result.blobs if b.polarity == "bright")
    assert bright.centroid_px[0] == pytest.approx(203 - 1.2, abs=1.5)
    assert bright.centroid_px[1] == pytest.approx(143 - 0.7, abs=1.5)


def test_unrelated_image_is_unalignable_not_defective(scene):
    _, model = scene
    other = np.random.default_rng(5).integers(0, 255, model.shape, dtype=np.uint8)
    result = cmp.compare(model, other)
    assert result.unalignable and not result.defective
    assert "quality" in result.reason


def test_variation_model_round_trips(tmp_path, scene):
    _, model = scene
    model.save(tmp_path / "ref.npz")
    again = VariationModel.load(tmp_path / "ref.npz")
    assert again.version == model.version and np.array_equal(again.upper, model.upper)


def test_thresholds_must_be_sane():
    with pytest.raises(ValueError, match="abs_dark"):
        ThresholdModel(abs_dark=-1)
    with pytest.raises(ValueError, match="at least 2"):
        teach([np.zeros((4, 4), np.uint8)])


def test_overlay_marks_blobs(scene):
    tex, model = scene
    bad = shifted(tex, 0, 0)
    bad[100:108, 100:108] = 255
    result = cmp.compare(model, bad)
    pic = cmp.overlay(bad, result)
    assert pic.shape == (*bad.shape[:2], 3) and (pic != bad).any()


def test_edge_tolerance_absorbs_subpixel_edge_motion():
    """A sharp edge that moves by a fraction of a pixel between teach and inspection is not a
    defect with the default 1 px edge tolerance, but is flagged without it."""

    def edge(x0):
        img = np.zeros((200, 200, 3), np.float32)
        xs = np.arange(200)[None, :, None]
        img[:] = np.clip((xs - x0) * 255.0, 0, 255)  # a one-pixel ramp from dark to white
        return img.astype(np.uint8)

    goods = [edge(100.0), edge(100.0), edge(100.0)]
    tight = teach(goods, ThresholdModel(edge_px=0))
    tolerant = teach(goods, ThresholdModel(edge_px=1))
    moved = edge(100.6)
    # register on a blank image would be ill-posed: compare the thresholds directly
    assert (moved < tight.lower).any() or (moved > tight.upper).any()
    assert not ((moved < tolerant.lower).any() or (moved > tolerant.upper).any())


def test_registers_on_the_textured_part_of_a_mostly_dark_image():
    """Regression (shift): a specular part is mostly dark; the fixed central window saw nothing
    and every such capture came out unalignable."""
    tex = textured((400, 400))
    dark = np.zeros_like(tex)
    dark[4:70, 300:396] = tex[4:70, 300:396]  # glints only in a corner, outside the centre
    goods = [shifted(dark, 0, 0, noise=0.5, seed=s) for s in range(4)]
    model = teach(goods, ThresholdModel())
    result = cmp.compare(model, shifted(dark, 1.4, -0.9, noise=0.5, seed=7))
    assert not result.unalignable, result.reason
    assert result.registration.dx_px == pytest.approx(1.4, abs=0.2)
    assert result.registration.dy_px == pytest.approx(-0.9, abs=0.2)


def test_small_but_strong_deviation_is_a_defect_faint_small_one_is_not(scene):
    """Regression (shift): a crater's glint of a few pixels, 240 DN beyond the band, was dropped
    by the area filter that is there to reject faint specks."""
    tex, model = scene
    settings = cmp.CompareSettings(min_area_px=8, strong_dn=20)
    glint = shifted(tex, 0.4, 0.2, noise=1.5, seed=4)
    glint[150:152, 150:152] = 255  # 4 px, far beyond any band
    assert cmp.compare(model, glint, settings).defective
    speck = shifted(tex, 0.4, 0.2, noise=1.5, seed=4)
    speck[150:152, 150:152] = np.clip(model.upper[150:152, 150:152].astype(int) + 3, 0, 255)
    assert not cmp.compare(model, speck, settings).defective


def _glints(spots, shape=(240, 240), tex_seed=3):
    """A dark specular-like image: texture in one corner for registration, and small glints."""
    tex = textured(shape, seed=tex_seed)
    img = np.zeros_like(tex)
    img[4:60, 4:120] = tex[4:60, 4:120]
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    for x, y in spots:
        img += (240.0 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.2**2)))[..., None]
    return np.clip(img, 0, 255)


def test_a_glint_moved_by_placement_is_explained_by_a_local_shift_a_new_glint_is_not():
    """Regression (shift): glints on a specular part move with a 0.05 mm placement error by a
    pixel or two, independently of the pattern that registration aligns; each left a 1-2 px
    blob far beyond the band and rejected good parts. A blob that a local shift of the golden
    bands (up to local_shift_px) explains is placement, not a defect."""
    golden = _glints([(150, 150), (190, 100)])
    goods = [shifted(golden, 0, 0, noise=0.5, seed=s) for s in range(5)]
    model = teach(goods, ThresholdModel(edge_px=1))
    moved = shifted(_glints([(152, 151), (190, 100)]), 0, 0, noise=0.5, seed=9)
    strict = cmp.CompareSettings(min_area_px=8, strong_dn=20, local_shift_px=0)
    tolerant = cmp.CompareSettings(min_area_px=8, strong_dn=20, local_shift_px=2)
    assert cmp.compare(model, moved, strict).defective
    assert not cmp.compare(model, moved, tolerant).defective
    new = shifted(_glints([(150, 150), (190, 100), (100, 180)]), 0, 0, noise=0.5, seed=9)
    result = cmp.compare(model, new, tolerant)
    assert result.defective
    (blob,) = result.blobs
    assert abs(blob.centroid_px[0] - (100 - 6)) < 2 and abs(blob.centroid_px[1] - (180 - 6)) < 2


def test_envelope_covers_a_glint_that_one_taught_part_showed():
    """A glint of height g seen on 1 of 40 taught parts: mean + 5 std reaches only about
    g (1/40 + 5/sqrt(40)) = 0.82 g, so the next part showing it is rejected; with the envelope
    the taught maximum bounds the band."""
    rng = np.random.default_rng(7)
    goods = [np.clip(rng.normal(40, 1.0, (64, 64, 1)), 0, 255).astype(np.uint8) for _ in range(40)]
    goods[3][30:33, 30:33] = 140  # the glint, on one taught part only
    plain = teach(goods, ThresholdModel(abs_bright=6, var_bright=5, edge_px=0))
    env = teach(goods, ThresholdModel(abs_bright=6, var_bright=5, edge_px=0, envelope=True))
    part = goods[0].copy()
    part[30:33, 30:33] = 138
    assert (part[30:33, 30:33] > plain.upper[30:33, 30:33]).all()
    assert (part[30:33, 30:33] <= env.upper[30:33, 30:33]).all()
    # Where the taught images agree (noise only) the envelope moves few pixels, and little:
    # only the tail of the noise reaches past mean + abs - envelope_dn.
    quiet = (slice(0, 20), slice(0, 20))
    for a, b in ((env.upper, plain.upper), (plain.lower, env.lower)):
        widen = a[quiet].astype(int) - b[quiet].astype(int)
        assert widen.min() >= 0 and widen.max() <= 2 and (widen > 0).mean() < 0.1


def test_envelope_survives_save_and_load(tmp_path):
    rng = np.random.default_rng(8)
    goods = [np.clip(rng.normal(40, 2.0, (16, 16, 3)), 0, 255).astype(np.uint8) for _ in range(4)]
    model = teach(goods, ThresholdModel(envelope=True, envelope_dn=2))
    model.save(tmp_path / "m.npz")
    back = VariationModel.load(tmp_path / "m.npz")
    assert back.thresholds.envelope and back.thresholds.envelope_dn == 2
    assert np.array_equal(back.upper, model.upper) and np.array_equal(back.lower, model.lower)
    assert np.array_equal(back.hi, model.hi)


def test_envelope_must_be_a_bool():
    with pytest.raises(ValueError, match="envelope"):
        ThresholdModel(envelope=1)  # type: ignore[arg-type]
