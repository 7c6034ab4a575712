"""The coverage audit's plumbing (``cell diag coverage-audit``): the faces a recipe's audit
confirms narrow the shift's seeding area, and the audit's renders hold defects far enough apart
to attribute each blob."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from cell.compose.diag import coverage_audit
from cell.planning.coverage import covered_faces
from cell.planning.parts import load_mesh
from cell.planning.rig import mesh_path
from cell.recipe.schema import load_recipe

ROOT = Path(__file__).resolve().parents[1]


def _recipe():
    return load_recipe(ROOT / "recipes" / "emblem-interlaced-xy.yaml")


def test_audit_keeps_only_confirmed_planner_faces(tmp_path: Path) -> None:
    rec = _recipe()
    planner = covered_faces(rec, audited=False)
    keep = [*planner[::3].tolist(), int(planner.max()) + 1]  # one face the planner never claimed
    (tmp_path / "audit.json").write_text(json.dumps({"faces": keep}))
    plan = dict(rec.extra.get("plan", {}), audit={"faces": str(tmp_path / "audit.json")})
    audited = dataclasses.replace(rec, extra=dict(rec.extra, plan=plan))
    got = covered_faces(audited)
    assert got.tolist() == planner[::3].tolist()
    assert covered_faces(audited, audited=False).tolist() == planner.tolist()


def test_the_recipe_names_the_audit_that_cell_diag_writes() -> None:
    """The emblem recipe's audited faces are the output of ``cell diag coverage-audit`` in the
    format it writes (the figures, then the face list on one line), not of a script."""
    rec = _recipe()
    audit = rec.extra["plan"]["audit"]
    assert audit["tool"] == coverage_audit.TOOL
    text = (ROOT / audit["faces"]).read_text()
    doc = json.loads(text)
    figures = {k: v for k, v in doc.items() if k != "faces"}
    again = coverage_audit.audit_text({**figures, "tool": doc["tool"]}, np.asarray(doc["faces"]))
    assert again == text
    assert doc["confirmed_faces_n"] == len(doc["faces"])


def test_audit_samples_every_kind_on_every_face_and_batches_apart() -> None:
    rec = _recipe()
    mesh = load_mesh(mesh_path(rec))
    faces = covered_faces(rec, audited=False)[:200]
    defects = coverage_audit.samples(mesh, faces, 0.45, seed=1)
    assert len(defects) == 3 * len(faces)
    assert {(d["face"], d["kind"]) for d in defects} == {
        (int(f), k) for f in faces for k in ("crater", "crack", "colour")
    }
    groups = coverage_audit.batches(defects, per=16, seed=1)
    assert sorted(i for g in groups for i in g) == list(range(len(defects)))
    pts = np.array([d["point_mm"] for d in defects])
    for g in groups:
        assert len(g) <= 16
        d = np.linalg.norm(pts[g][:, None] - pts[g][None], axis=-1)
        assert (d[~np.eye(len(g), dtype=bool)] >= coverage_audit.SPACING_MM).all()
