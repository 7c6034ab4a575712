from pathlib import Path

import pytest

from cell.recipe.schema import load_recipe, parse
from cell.recipe.yamlnodes import SchemaError, load

ROOT = Path(__file__).resolve().parents[1]


def test_plate_recipe_loads():
    r = load_recipe(ROOT / "recipes" / "plate.yaml")
    assert r.id == 1 and r.pattern.kind == "interlaced-xy" and r.pattern.levels == 120
    assert r.captures[0].standoff_mm == 300
    assert r.golden_dir().name == "plate-12mm"


def test_errors_name_line_and_field_and_are_all_reported():
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    text = text.replace("levels: 120", "levels: many").replace("yaw_deg: 0", "yaw_deg: 200")
    text = text.replace("kind: interlaced-xy", "kind: zigzag")
    with pytest.raises(SchemaError) as info:
        parse(load(text, "bad.yaml"), "bad.yaml")
    msg = str(info.value)
    assert "3 problem(s)" in msg
    assert "pattern.levels: expected an integer" in msg and "'many'" in msg
    assert "captures[0].yaw_deg: expected a number in [-90.0, 90.0], got 200" in msg
    assert "pattern.kind: expected one of" in msg
    line_of_levels = next(n for n, ln in enumerate(text.splitlines(), 1) if "levels: many" in ln)
    assert f"line {line_of_levels}: pattern.levels" in msg


def test_unknown_and_missing_fields():
    text = "id: 3\nname: x\nversion: 1\nparts: {}\n"
    with pytest.raises(SchemaError) as info:
        parse(load(text, "x.yaml"), "x.yaml")
    msg = str(info.value)
    assert "line 4: recipe.parts: unknown field" in msg
    assert "captures: expected a non-empty list" in msg


def test_duplicate_keys_and_bad_yaml_are_refused():
    with pytest.raises(SchemaError, match="duplicate key 'id'"):
        load("id: 1\nid: 2\n", "d.yaml")
    with pytest.raises(SchemaError, match="not valid YAML"):
        load("id: [1,\n", "b.yaml")


def test_emblem_recipe_tolerates_local_glint_motion_and_the_limit_is_checked():
    r = load_recipe(ROOT / "recipes" / "emblem-interlaced-xy.yaml")
    assert r.detection.local_shift_px == 1
    assert load_recipe(ROOT / "recipes" / "plate.yaml").detection.local_shift_px == 0
    text = (ROOT / "recipes" / "emblem-interlaced-xy.yaml").read_text()
    text = text.replace("local_shift_px: 1,", "local_shift_px: 20,")
    with pytest.raises(SchemaError, match=r"detection.local_shift_px: expected"):
        parse(load(text, "bad.yaml"), "bad.yaml")


def test_pattern_shift_is_read_in_regions_and_checked():
    text = (ROOT / "recipes" / "plate.yaml").read_text()
    ok = text.replace("standoff_mm: 300}", "standoff_mm: 300, pattern_shift: {x: 0.5, y: 0.25}}", 1)
    assert parse(load(ok, "ok.yaml"), "ok.yaml").captures[0].pattern_shift == (0.5, 0.25)
    assert load_recipe(ROOT / "recipes" / "plate.yaml").captures[0].pattern_shift == (0.0, 0.0)
    bad = text.replace("standoff_mm: 300}", "standoff_mm: 300, pattern_shift: {x: 1, z: 0}}", 1)
    with pytest.raises(SchemaError) as info:
        parse(load(bad, "bad.yaml"), "bad.yaml")
    msg = str(info.value)
    assert "captures[0].pattern_shift.x: expected a number in [0.0, 0.999], got 1" in msg
    assert "captures[0].pattern_shift.z: unknown field" in msg
