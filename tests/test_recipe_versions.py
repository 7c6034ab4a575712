"""Authored recipe versions in the cell's data folder: every save a new immutable version with
its diff, names that cannot leave DATA/recipes, the active pointer the cell builds from."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cell import config
from cell.compose.build import load_book
from cell.recipe import versions
from cell.recipe.yamlnodes import SchemaError

ROOT = Path(__file__).resolve().parents[1]
DEMO = (ROOT / "recipes" / "emblem-demo.yaml").read_text()


def test_each_save_is_a_new_immutable_version_with_a_diff(tmp_path):
    v1, d1 = versions.save_version(tmp_path, "emblem", DEMO, "erik")
    assert v1.version == 1 and v1.path == tmp_path / "recipes" / "emblem" / "v1.yaml"
    assert "+name: emblem" in d1 and d1.startswith("--- (none)")
    assert not os.access(v1.path, os.W_OK) or os.geteuid() == 0  # read-only (root writes anyway)
    assert (v1.path.stat().st_mode & 0o222) == 0
    v2, d2 = versions.save_version(
        tmp_path, "emblem", DEMO.replace("yaw_deg: 10.0", "yaw_deg: 12.0", 1), "erik"
    )
    assert v2.version == 2 and v2.based_on == 1
    assert "-- yaw_deg: 10.0\n+- yaw_deg: 12.0\n" in d2 and "-version: 1\n+version: 2\n" in d2
    assert "version: 2" in v2.path.read_text()
    listed = versions.versions(tmp_path, "emblem")
    assert [v.version for v in listed] == [1, 2] and listed[0].author == "erik"
    assert len(listed[1].sha256) == 64


def test_a_recipe_that_does_not_validate_is_not_saved(tmp_path):
    with pytest.raises(SchemaError, match="captures"):
        versions.save_version(
            tmp_path, "emblem", DEMO.replace("captures:", "captures: []\nx:"), "e"
        )
    assert versions.versions(tmp_path, "emblem") == []


@pytest.mark.parametrize(
    "name", ["../x", "/etc", "a/b", "..", ".", "", "Emblem", "a" * 65, "a\x00"]
)
def test_names_cannot_leave_the_data_folder(tmp_path, name):
    with pytest.raises(versions.VersionError):
        versions.folder(tmp_path, name)


@pytest.mark.parametrize("name", ["../x.ply", "a/b.ply", ".hidden", "x..ply"])
def test_part_file_names_are_one_name(name):
    with pytest.raises(versions.VersionError):
        versions.check_part_file(name)


def test_the_cell_builds_with_the_active_version(tmp_path):
    """The active version takes the place of the config's recipe with the same id."""
    cfg = config.load(None).with_data_dir(tmp_path)
    config_recipe = load_book(cfg).get(13998)
    assert config_recipe is not None and config_recipe.name == "emblem-interlaced-xy"
    text = DEMO.replace("id: 13999", "id: 13998").replace(
        "mesh: parts/emblem.ply", "mesh: builtin:emblem"
    )
    versions.save_version(tmp_path, "emblem", text, "erik")
    versions.save_version(
        tmp_path, "emblem", text.replace("yaw_deg: 10.0", "yaw_deg: 11.0"), "erik"
    )
    with pytest.raises(versions.VersionError):
        versions.activate(tmp_path, "emblem", 3)
    versions.activate(tmp_path, "emblem", 2)
    assert versions.active(tmp_path) == {"emblem": 2}
    active = load_book(cfg).get(13998)
    assert active is not None and (active.name, active.version) == ("emblem", 2)
    # a teach of one authored version builds its book from that file alone
    one = config.CellConfig(
        cfg.source,
        cfg.cell,
        cfg.devices,
        cfg.recipes_dir,
        (versions.version_path(tmp_path, "emblem", 1),),
        cfg.data_dir,
    )
    assert [load_book(one).get(i).version for i in load_book(one).ids()] == [1]  # type: ignore[union-attr]


def test_a_broken_active_version_stops_the_cell_from_building(tmp_path):
    (tmp_path / "recipes").mkdir()
    (tmp_path / "recipes" / "active.json").write_text('{"emblem": 4}')
    with pytest.raises(config.ConfigError, match="active emblem v4"):
        load_book(config.load(None).with_data_dir(tmp_path))
