"""Fuzzing the recipe schema (cell.recipe.schema, over cell.recipe.yamlnodes): generated recipes
parse to what they say; mutated ones parse or are refused with a SchemaError whose every line
names the field (and its line, where the field is in the file); nothing else ever escapes."""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath
from typing import Any

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from cell.hal import PATTERN_KINDS
from cell.recipe.schema import MATERIALS, PIXEL_FORMATS, Recipe, load_recipe, parse
from cell.recipe.yamlnodes import SchemaError, load

from .strategies import ESCAPING, INSIDE, field_name, mutated, mutated_text

ROOT = Path(__file__).resolve().parents[2]
BASES = {
    name: yaml.safe_load((ROOT / "recipes" / name).read_text())
    for name in ("plate.yaml", "emblem-demo.yaml")
}
TEXTS = {name: (ROOT / "recipes" / name).read_text() for name in BASES}
LINE = re.compile(r"^(?:line \d+: )?\S.*: \S")

finite = {"allow_nan": False, "allow_infinity": False}
SAFE_NAME = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._-]{0,20}", fullmatch=True)


@st.composite
def valid_recipes(draw: st.DrawFn) -> dict[str, Any]:
    kind = draw(st.sampled_from(PATTERN_KINDS))
    captures = []
    for _ in range(draw(st.integers(1, 4))):
        cap: dict[str, Any] = {
            "yaw_deg": draw(st.floats(-90, 90, **finite)),
            "pitch_deg": draw(st.floats(-90, 90, **finite)),
            "standoff_mm": draw(st.floats(10, 2000, **finite)),
        }
        if draw(st.booleans()):
            cap["roi"] = {
                "x_px": draw(st.integers(0, 1 << 16)),
                "y_px": draw(st.integers(0, 1 << 16)),
                "width_px": draw(st.integers(1, 1 << 16)),
                "height_px": draw(st.integers(1, 1 << 16)),
            }
        if draw(st.booleans()):
            cap["pattern_shift"] = {
                "x": draw(st.floats(0, 0.999, **finite)),
                "y": draw(st.floats(0, 0.999, **finite)),
            }
        captures.append(cap)
    return {
        "schema": "cell-recipe/1",
        "id": draw(st.integers(1, 65535)),
        "name": draw(SAFE_NAME),
        "version": draw(st.integers(1, 1 << 31)),
        "part": {
            "mesh": draw(st.sampled_from(["builtin:plate-12mm", "parts/emblem.ply"]) | INSIDE),
            "material": draw(st.sampled_from(MATERIALS)),
        },
        "pattern": {
            "kind": kind,
            "rog_mm": draw(st.floats(0.01, 100, **finite)),
            "levels": draw(st.integers(1 if kind == "reference" else 2, 4096)),
            "colour": draw(st.booleans()),
            "brightness_pct": draw(st.floats(0, 100, **finite)),
        },
        "camera": {
            "exposure_us": draw(st.floats(1, 1e7, **finite)),
            "gain_db": draw(st.floats(0, 48, **finite)),
            "pixel_format": draw(st.sampled_from(PIXEL_FORMATS)),
        },
        "captures": captures,
        "detection": {"edge_px": draw(st.integers(0, 5)), "envelope": draw(st.booleans())},
        "golden": {"path": draw(INSIDE)},
    }


def parse_text(text: str, source: str = "fuzz.yaml") -> Recipe:
    return parse(load(text, source), source)


def assert_clear(err: SchemaError, source: str = "fuzz.yaml") -> None:
    """A SchemaError lists at least one problem, each naming where (field or line) and what."""
    assert err.errors, "a SchemaError with no problem in it"
    assert str(err).startswith(f"{source}: {len(err.errors)} problem(s)")
    for line in err.errors:
        assert isinstance(line, str) and LINE.match(line), f"unclear problem: {line!r}"


@given(valid_recipes())
def test_generated_recipes_parse_to_what_they_say(doc: dict[str, Any]) -> None:
    recipe = parse_text(yaml.safe_dump(doc, sort_keys=False))
    assert (recipe.id, recipe.name, recipe.version) == (doc["id"], doc["name"], doc["version"])
    assert recipe.part.mesh == doc["part"]["mesh"]
    assert recipe.pattern.levels == doc["pattern"]["levels"]
    assert len(recipe.captures) == len(doc["captures"])
    for cap, raw in zip(recipe.captures, doc["captures"], strict=True):
        assert cap.yaw_deg == raw["yaw_deg"] and cap.standoff_mm == raw["standoff_mm"]
        if "roi" in raw:
            assert cap.roi is not None and cap.roi.width_px == raw["roi"]["width_px"]
    assert recipe.golden.path == doc["golden"]["path"]


@given(st.sampled_from(sorted(BASES)).flatmap(lambda name: mutated(BASES[name])))
def test_mutated_recipes_parse_or_name_the_field(case: tuple[Any, tuple[Any, ...], str]) -> None:
    doc, path, _op = case
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    try:
        parse_text(text)
    except SchemaError as err:
        assert_clear(err)
        # the problem is reported at the mutated field or a field around it (its section)
        section = field_name(path[:1]) if path[0] != "captures" else "captures"
        named = [e for e in err.errors if section in e or "recipe" in e]
        assert named, f"mutating {field_name(path)} reported {err.errors}"


@given(st.sampled_from(sorted(TEXTS)).flatmap(lambda name: mutated_text(TEXTS[name])))
def test_edited_recipe_texts_parse_or_fail_clearly(text: str) -> None:
    try:
        parse_text(text)
    except SchemaError as err:
        assert_clear(err)


def climbs_out(path: str) -> bool:
    """Whether a relative path leaves the folder it is resolved against (reference model)."""
    depth = 0
    for part in PurePosixPath(path).parts:
        depth += -1 if part == ".." else (0 if part == "." else 1)
        if depth < 0:
            return True
    return False


@given(st.sampled_from(["part", "golden"]), ESCAPING | INSIDE)
def test_paths_that_leave_the_recipe_folder_are_refused(section: str, path: str) -> None:
    doc = dict(BASES["plate.yaml"])
    key = "mesh" if section == "part" else "path"
    doc[section] = {**doc[section], key: path}
    text = yaml.safe_dump(doc, sort_keys=False)
    absolute = PurePosixPath(path).is_absolute()
    # a mesh is only read: it may be named relative to the recipe from elsewhere (cell plan
    # does); golden data is written: it stays in the recipe's folder
    # (docs/decisions/0006-paths-stay-in-their-folders.md)
    refused = absolute or (section == "golden" and climbs_out(path))
    try:
        recipe = parse_text(text)
    except SchemaError as err:
        assert refused, f"{section}.{key}: {path!r} refused: {err.errors}"
        assert_clear(err)
        assert any(f"{section}.{key}" in e for e in err.errors), err.errors
    else:
        assert not refused, f"{section}.{key}: {path!r} accepted"
        base = Path("/recipes/x")
        assert (base / recipe.golden.path).resolve().is_relative_to(base)


@given(INSIDE)
def test_paths_inside_the_recipe_folder_are_kept(path: str) -> None:
    doc = dict(BASES["plate.yaml"])
    doc["golden"] = {"path": path}
    doc["part"] = {**doc["part"], "mesh": path}
    recipe = parse_text(yaml.safe_dump(doc, sort_keys=False))
    assert recipe.golden.path == path and recipe.part.mesh == path


@given(
    st.text(max_size=12)
    | st.sampled_from(["..", ".", "a/b", "a\\b", " ", "x\ty", "../x", "n" * 201, "é" * 101])
)
def test_a_recipe_name_is_one_file_name(name: str) -> None:
    doc = {**BASES["plate.yaml"], "name": name}
    try:
        recipe = parse_text(yaml.safe_dump(doc, allow_unicode=True))
    except SchemaError as err:
        assert_clear(err)
        assert any("recipe.name" in e for e in err.errors), err.errors
    else:
        golden = Path("/data/golden")
        assert (golden / f"{recipe.name}-v1").resolve().parent == golden


# ------------------------------------------------------------- what the fuzzing found (plain)


def test_found_a_missing_roi_field_is_reported_not_a_type_error() -> None:
    text = TEXTS["plate.yaml"].replace(
        "standoff_mm: 300}", "standoff_mm: 300, roi: {y_px: 0, width_px: 8, height_px: 8}}"
    )
    with pytest.raises(SchemaError, match=r"captures\[0\]\.roi\.x_px: required"):
        parse_text(text)


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
@pytest.mark.parametrize("field", ["id", "version"])
def test_found_a_non_finite_integer_is_reported_not_a_value_error(field: str, value: str) -> None:
    text = TEXTS["plate.yaml"].replace(f"\n{field}: 1\n", f"\n{field}: {value}\n")
    assert f"{field}: {value}" in text
    # int(nan) was a ValueError, int(inf) an OverflowError, out of the schema check
    with pytest.raises(SchemaError, match=rf"recipe\.{field}: expected an integer"):
        parse_text(text)


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("a: &x [*x]\n", "alias"),  # recursive: was a RecursionError
        ("a: &x [1, 2]\nb: [*x, *x, *x]\n", "alias"),  # nested ones grow exponentially
        ("id: !foo 3\n", "not valid YAML"),  # was yaml's ConstructorError
        ("id: !!binary xyz\n", "not valid YAML"),
        ("id: !!timestamp x\n", "not valid YAML"),  # was an AttributeError inside PyYAML
        ("[" * 1500 + "]" * 1500, "not valid YAML"),  # was a RecursionError
    ],
)
def test_found_yaml_that_broke_the_loader_is_refused(text: str, what: str) -> None:
    with pytest.raises(SchemaError, match=what):
        load(text, "x.yaml")


def test_found_a_recipe_that_is_not_text_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00id: 1\n")
    with pytest.raises(SchemaError, match="cannot read"):
        load_recipe(path)


def test_found_golden_data_cannot_be_written_outside_the_recipe_folder() -> None:
    for bad in ("../../etc", "/var/lib/x", "golden/../../x"):
        text = TEXTS["plate.yaml"].replace("path: golden/plate-12mm", f"path: {bad}")
        with pytest.raises(SchemaError, match=r"line \d+: golden\.path: .* (absolute|leaves)"):
            parse_text(text)
    text = TEXTS["plate.yaml"].replace("mesh: builtin:plate-12mm", "mesh: /etc/passwd")
    with pytest.raises(SchemaError, match=r"part\.mesh: '/etc/passwd' is absolute"):
        parse_text(text)
    text = TEXTS["plate.yaml"].replace("mesh: builtin:plate-12mm", "mesh: " + "a" * 256)
    # the planner's lookup of such a mesh was an OSError (file name too long)
    with pytest.raises(SchemaError, match=r"part\.mesh: a name in the path is longer than 255"):
        parse_text(text)
    text = TEXTS["plate.yaml"].replace("name: plate-12mm", "name: " + "n" * 201)
    with pytest.raises(SchemaError, match=r"recipe\.name: longer than 200 bytes"):
        parse_text(text)
    text = TEXTS["plate.yaml"].replace("name: plate-12mm", "name: ../../x")
    with pytest.raises(SchemaError, match=r"recipe\.name: '\.\./\.\./x' is not one file name"):
        parse_text(text)


def test_an_absolute_golden_path_inside_the_recipe_folder_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    for golden, ok in ((tmp_path / "golden", True), (tmp_path.parent / "elsewhere", False)):
        path.write_text(TEXTS["plate.yaml"].replace("path: golden/plate-12mm", f"path: {golden}"))
        if ok:
            assert load_recipe(path).golden_dir() == golden.resolve()
        else:
            with pytest.raises(SchemaError, match=r"golden\.path: .* is absolute"):
                load_recipe(path)
    with pytest.raises(SchemaError, match=r"golden\.path: .* is absolute"):  # no folder known
        parse_text(TEXTS["plate.yaml"].replace("golden/plate-12mm", str(tmp_path / "golden")))


def test_the_shipped_recipes_still_load() -> None:
    for path in sorted((ROOT / "recipes").glob("*.yaml")):
        recipe = load_recipe(path)
        assert recipe.golden_dir().is_relative_to(path.parent.resolve())
