"""``cell recipe check``: a recipe that would run exits 0; one that would not exits 2 naming
every reason (schema at its field, an unreachable pose, a region off the sensor, a missing mesh,
no golden data), checked against the cell's model (the robot's collision model) with no device."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cell import config
from cell.cli import main
from cell.compose.recipe_check import cell_model
from cell.recipe.check import check_file, check_text

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "recipes" / "emblem-demo.yaml"


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    return cell_model(config.load(None).with_data_dir(data))


def edited(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    """The demo recipe with one text edit, beside a copy of its part."""
    shutil.copytree(ROOT / "recipes" / "parts", tmp_path / "parts", dirs_exist_ok=True)
    text = DEMO.read_text()
    assert old in text
    out = tmp_path / "edited.yaml"
    out.write_text(text.replace(old, new, count))
    return out


def test_the_demo_recipe_would_run_before_its_teach(model):
    result = check_file(DEMO, model, golden=False)
    assert result.ok, result.problems
    assert [c["reachable"] for c in result.captures] == [True] * 4
    assert result.cycle_s is not None and result.cycle_s > 0.2  # 4 exposures of 41.7 ms + moves
    assert result.golden == "skipped"


def test_without_golden_data_it_would_not_run_and_says_teach(model):
    result = check_file(DEMO, model)
    assert not result.ok and result.kinds == ["golden"]
    assert "cell teach" in result.problems[0] and result.golden == "none"


def test_an_unreachable_pose_is_named(model, tmp_path):
    bad = edited(tmp_path, "standoff_mm: 300.0", "standoff_mm: 1500.0")
    result = check_file(bad, model, golden=False)
    assert result.kinds == ["reach"]
    assert result.problems[0].startswith("capture 0 (yaw 10, pitch 0, standoff 1500 mm)")
    assert result.captures[0]["reachable"] is False and result.captures[2]["reachable"] is True


def test_a_region_off_the_sensor_and_a_missing_mesh(model, tmp_path):
    bad = edited(tmp_path, "x_px: 504, y_px: 352", "x_px: 2000, y_px: 352")
    (tmp_path / "parts" / "emblem.ply").unlink()
    result = check_file(bad, model, golden=False)
    assert set(result.kinds) == {"mesh", "camera"}
    assert any("outside the 2448 x 2048 sensor" in p for p in result.problems)


def test_schema_errors_name_line_and_field(model, tmp_path):
    result = check_text(
        DEMO.read_text().replace("yaw_deg: -10.0", "yaw_deg: 120", 1), "x.yaml", tmp_path, model
    )
    assert result.kinds == ["schema"]
    assert "captures[2].yaw_deg: expected a number in [-90.0, 90.0], got 120" in result.problems[0]
    assert result.problems[0].startswith("line ")


def test_cli_exit_codes_and_reasons(tmp_path, capsys):
    data = ["--data", str(tmp_path / "data")]
    assert main(["recipe", "check", str(DEMO), "--before-teach", *data]) == 0
    assert "OK: emblem-demo v1 (id 13999) would run on sim-cell" in capsys.readouterr().out
    bad = edited(tmp_path, "standoff_mm: 300.0", "standoff_mm: 1500.0")
    assert main(["recipe", "check", str(DEMO), str(bad), "--json", *data]) == 2
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [x["ok"] for x in lines] == [False, False]
    assert [p["kind"] for p in lines[1]["problems"]] == ["reach", "golden"]
    assert main(["recipe", "check", str(DEMO), "--config", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read config" in capsys.readouterr().err


def test_serve_check_answers_line_for_line(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "cell", "recipe", "serve-check", "--data", str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    assert proc.stdin is not None and proc.stdout is not None
    try:
        assert json.loads(proc.stdout.readline()) == {"ready": "sim-cell"}
        requests = [
            {"path": str(DEMO), "golden": False},
            {"text": "id: [", "source": "v1.yaml", "folder": str(tmp_path)},
            {"nonsense": 1},
        ]
        for r in requests:
            proc.stdin.write(json.dumps(r) + "\n")
        proc.stdin.flush()
        answers = [json.loads(proc.stdout.readline()) for _ in requests]
    finally:
        proc.stdin.close()
        proc.wait(30)
        proc.stdout.close()
    assert answers[0]["ok"] is True and answers[0]["golden"] == "skipped"
    assert answers[1]["problems"][0]["kind"] == "schema"
    assert answers[2]["ok"] is False and "KeyError" in answers[2]["error"]
    assert proc.returncode == 0


def test_preview_renders_a_capture_of_the_golden_part(tmp_path, capsys):
    """The camera twin's render of one capture: the sensor region's size, the capture's own
    exposure and phase."""
    import cv2

    recipe = edited(
        tmp_path,
        "- yaw_deg: 10.0\n  pitch_deg: 0.0\n  standoff_mm: 300.0\n  roi: {x_px: 504, y_px: 352, width_px: 1448, height_px: 1320}\n  pattern_shift",
        "- yaw_deg: 10.0\n  pitch_deg: 0.0\n  standoff_mm: 300.0\n  exposure_us: 20000\n  roi: {x_px: 504, y_px: 352, width_px: 1448, height_px: 1320}\n  pattern_shift",
    )
    out = tmp_path / "p.png"
    assert main(["recipe", "preview", str(recipe), "--capture", "1", "--out", str(out)]) == 0
    said = json.loads(capsys.readouterr().out)
    assert said["exposure_us"] == 20000 and said["pattern_shift"] == [0.5, 0.5]
    image = cv2.imread(str(out))
    assert image.shape == (1320, 1448, 3) and image.max() > 50  # the lit part, not black
    assert main(["recipe", "preview", str(recipe), "--capture", "4", "--out", str(out)]) == 2
