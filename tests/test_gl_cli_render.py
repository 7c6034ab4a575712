"""``cell render``: the PNG the sensor records, the float radiance and the scene JSON."""

from __future__ import annotations

import json

import cv2
import numpy as np
from PIL import Image

from cell.cli import main
from sim.camera import plate
from sim.camera.scene import Scene


def test_render_writes_png_npy_and_scene_json(tmp_path, capsys):
    rc = main(
        [
            "render", "--out", str(tmp_path), "--material", "dielectric", "--pattern", "linear-x",
            "--rog-mm", "0.6", "--view-deg", "20", "--light-deg", "20", "--px-per-mm", "3",
            "--defects", "crater", "--quality", "draft", "--engine", "gl",
        ]
    )  # fmt: skip
    assert rc == 0
    meta = json.loads((tmp_path / "render.json").read_text())
    scene = Scene.from_dict(meta["scene"])
    assert scene.material.name == "dielectric" and scene.defects.kind == "crater"
    assert scene.lighting.levels == 10  # Table 3's count for a linear kind
    w, h = plate.image_size(scene)
    radiance = np.load(tmp_path / "render.npy")
    assert radiance.shape == (h, w, 3) and radiance.dtype == np.float32
    png = np.asarray(Image.open(tmp_path / "render.png"))
    assert png.shape == (h, w, 3) and png.dtype == np.uint8
    assert np.array_equal(png, np.rint(np.clip(radiance, 0, 1) * 255).astype(np.uint8))
    assert meta["image_px"] == [w, h] and meta["engine"] == "gl"
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["png"].endswith(".png")


def test_render_again_from_the_scene_json_with_another_engine(tmp_path):
    assert main(["render", "--out", str(tmp_path / "a"), "--px-per-mm", "2", "--quality", "draft",
                 "--defects", "colour"]) == 0  # fmt: skip
    scene_json = tmp_path / "a" / "render.json"
    assert main(["render", "--out", str(tmp_path / "b"), "--scene", str(scene_json),
                 "--engine", "numpy", "--quality", "draft", "--bits", "12"]) == 0  # fmt: skip
    a = np.load(tmp_path / "a" / "render.npy")
    b = np.load(tmp_path / "b" / "render.npy")
    assert a.shape == b.shape
    assert float(np.abs(a - b).max()) < 1e-2
    # PIL reads 16-bit RGB PNGs as 8-bit; OpenCV keeps them (BGR order)
    png16 = cv2.imread(str(tmp_path / "b" / "render.png"), cv2.IMREAD_UNCHANGED)
    assert png16.dtype == np.uint16 and png16.shape == a.shape


def test_render_rejects_bad_values(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path), "--rog-mm", "0"]) == 2
    assert "rog-mm" in capsys.readouterr().err
