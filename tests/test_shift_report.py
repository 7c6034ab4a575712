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
    assert s.escapes == 1
    # covered seeded defects: crater (found), crack (reported far away: missed), colour (missed)
    assert s.detection_rate == 1 / 3
    assert s.by_kind["crater"] == (1, 1) and s.by_kind["crack"] == (0, 1)
    assert s.part_detection_rate == 3 / 4  # defective parts not passed OK


def test_report_files(tmp_path):
    path = write_report(parts(), tmp_path, {"recipe": "test"})
    assert path.exists() and (tmp_path / "shift.png").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["escapes"] == 1 and summary["meta"]["recipe"] == "test"
    assert "false-reject rate" in path.read_text()
