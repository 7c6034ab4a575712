import json

from cell.results.report import SeededDefect, ShiftPart, summarise, write_report
from cell.status import Verdict


def parts():
    d = SeededDefect
    return [
        ShiftPart(1, [], Verdict.OK, cycle_s=2.0),
        ShiftPart(2, [], Verdict.NOK, cycle_s=2.1),  # a false reject
        ShiftPart(
            3, [d("crater", 0.6, (1, 2, 0))], Verdict.NOK, reported_mm=[(1.2, 2.1, 0)], cycle_s=2.2
        ),
        ShiftPart(
            4, [d("crack", 0.5, (5, 5, 0))], Verdict.NOK, reported_mm=[(-9, -9, 0)], cycle_s=2.0
        ),
        ShiftPart(5, [d("colour", 0.7, (0, 0, 0))], Verdict.OK, cycle_s=1.9),  # an escape
        ShiftPart(6, [d("crater", 0.6, (0, 0, 0), covered=False)], Verdict.INCOMPLETE),
    ]


def test_summary_counts_and_rates():
    s = summarise(parts())
    assert (s.parts, s.ok, s.nok, s.incomplete) == (6, 2, 3, 1)
    assert s.false_reject_rate == 0.5
    assert (s.escapes, s.escapes_covered) == (1, 1)  # the colour patch on part 5, passed OK
    # a detection rate counts defects anywhere on the part: crater (found), crack (reported far
    # away: missed), colour (escaped), and the crater on a face the recipe does not cover
    assert (s.seeded, s.seeded_covered, s.missed) == (4, 3, 3)
    assert s.detection_rate == 1 / 4 and s.detection_rate_covered == 1 / 3
    assert s.by_kind["crater"] == (1, 2) and s.by_kind["crack"] == (0, 1)
    assert s.part_detection_rate == 3 / 4  # defective parts not passed OK


def test_report_files(tmp_path):
    path = write_report(parts(), tmp_path, {"recipe": "test"})
    assert path.exists() and (tmp_path / "shift.png").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["escapes"] == 1 and summary["meta"]["recipe"] == "test"
    assert "false-reject rate" in path.read_text()
    assert "anywhere on the part" in path.read_text()


def test_the_escape_map_marks_each_seeded_defect(tmp_path):
    import numpy as np

    from cell.results.report import SurfaceView

    v = np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    surface = SurfaceView(v, f, inspectable=[0, 1], covered=[0])
    path = write_report(parts(), tmp_path, {"recipe": "test"}, None, surface)
    assert (tmp_path / "escapes.png").stat().st_size > 0
    assert "escapes.png" in path.read_text()
