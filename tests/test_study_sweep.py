"""The study's sweep as data: the paper's counts, subsets, and START:STOP:STEP parsing."""

from __future__ import annotations

import pytest

from sim.study import sweep


def test_full_sweep_is_the_papers_68000_images() -> None:
    full = sweep.Sweep()
    assert len(full.configs()) == 17
    assert full.case_count == 17_000
    assert full.image_count == 68_000
    assert full.row_count == 51_000
    cases = list(full.cases())
    assert len(cases) == 17_000
    assert len(set(cases)) == 17_000


def test_configs_follow_table_3() -> None:
    configs = {(c.pattern, c.rog_mm): c.levels for c in sweep.lighting_configs()}
    assert configs[("reference", sweep.REFERENCE_ROG_MM)] == 1
    for rog, n in ((0.1, 120), (0.2, 60), (0.3, 40), (0.6, 20)):
        assert configs[("interlaced-x", rog)] == n
        assert configs[("interlaced-xy", rog)] == n
        assert configs[("linear-x", rog)] == 10
        assert configs[("linear-xy", rog)] == 10


def test_subset_counts() -> None:
    s = sweep.Sweep(
        materials=("metal",),
        patterns=("reference", "interlaced-xy"),
        rog_mm=(0.1, 0.3),
        scales=(5.0,),
        view_deg=(0.0, 30.0),
        light_deg=(30.0,),
        defects=("crater",),
    )
    assert len(s.configs()) == 3  # the reference once, whatever the region sizes
    assert s.case_count == 6
    assert s.image_count == 12
    assert s.row_count == 6


def test_case_scenes() -> None:
    case = next(iter(sweep.Sweep(materials=("dielectric",), patterns=("linear-x",)).cases()))
    golden = case.scene()
    crack = case.scene("crack")
    assert golden.defects.kind == "none" and crack.defects.kind == "crack"
    assert golden.material.name == "dielectric" and golden.emitter == "projector"
    assert golden.exposure == crack.exposure == sweep.STUDY_EXPOSURE
    assert golden.with_(defects=crack.defects) == crack


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("0:90:10", tuple(float(a) for a in range(0, 91, 10))),
        ("1,2,5,10,15", (1.0, 2.0, 5.0, 10.0, 15.0)),
        ("0:30:10,45", (0.0, 10.0, 20.0, 30.0, 45.0)),
        ("0.1:0.3:0.1", (0.1, 0.2, 0.3)),
        ("0:3", (0.0, 1.0, 2.0, 3.0)),
        ("0:25:10", (0.0, 10.0, 20.0)),
        ("5", (5.0,)),
        ("10,10,5", (10.0, 5.0)),
    ],
)
def test_parse_values(text: str, values: tuple[float, ...]) -> None:
    assert sweep.parse_values(text) == pytest.approx(values)


@pytest.mark.parametrize("text", ["", "a", "0:90:0", "90:0:10", "1:2:3:4", "1,,2", "nan", "0:inf"])
def test_parse_values_refuses(text: str) -> None:
    with pytest.raises(ValueError):
        sweep.parse_values(text)


def test_parse_names() -> None:
    assert sweep.parse_names("crack, crater", sweep.STUDY_DEFECTS, "defect") == ("crack", "crater")
    assert sweep.parse_names("all", sweep.STUDY_DEFECTS, "defect") == sweep.STUDY_DEFECTS
    with pytest.raises(ValueError, match="unknown defect 'dent'"):
        sweep.parse_names("dent", sweep.STUDY_DEFECTS, "defect")


def test_sweep_refuses_bad_values() -> None:
    with pytest.raises(ValueError):
        sweep.Sweep(view_deg=(100.0,))
    with pytest.raises(ValueError):
        sweep.Sweep(materials=("wood",))
    with pytest.raises(ValueError):
        sweep.Sweep(defects=("none",))
    with pytest.raises(ValueError):
        sweep.lighting_configs(patterns=("stripes",))
