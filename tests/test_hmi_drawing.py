"""The part drawing: a top view of the recipe's part mesh as SVG, each distinct defect's place
marked and numbered as the part page lists it, cached per mesh; a plain frame, saying why,
where there is no mesh to draw."""

from __future__ import annotations

import re

import numpy as np
import trimesh
from fakes import make
from test_hmi_api import DEVICES, PASSWORD, FakeTime, Rig, client

from cell.cycle import Defect
from cell.hmi import HmiServer, Role, UserStore
from cell.hmi.drawing import Mark, drawing_svg, outline_of_mesh
from cell.recipe.book import RecipeBook
from cell.recipe.schema import load_recipe
from cell.results.store import ResultStore
from cell.status import PartResult, Verdict

DEMO = "recipes/emblem-demo.yaml"


def test_the_outline_is_the_meshs_silhouette_with_its_holes():
    ring = trimesh.creation.annulus(r_min=20.0, r_max=40.0, height=5.0)
    outline = outline_of_mesh(ring.vertices, ring.faces, "ring")
    x0, y0, x1, y1 = outline.bounds
    assert np.allclose([x0, y0, x1, y1], [-40, -40, 40, 40], atol=0.5)
    body = re.search(r'class="part" d="([^"]+)"', outline.svg).group(1)
    assert body.count("M") == 2 and 'fill-rule="evenodd"' in outline.svg  # outer ring and hole
    points = np.array(
        [[float(v) for v in p.split(",")] for p in re.findall(r"-?[\d.]+,-?[\d.]+", body)]
    )
    radii = np.hypot(points[:, 0], points[:, 1])
    assert radii.max() < 41 and radii.min() > 19  # nothing drawn in the hole


def test_marks_go_where_the_defects_are_and_a_missing_mesh_says_so():
    box = trimesh.creation.box((100, 60, 8))
    svg = drawing_svg(outline_of_mesh(box.vertices, box.faces, "box.ply"), [Mark(2, 10, 20)], "t")
    assert re.search(r'data-n="2"><circle cx="10.00" cy="-20.00"', svg)  # y up on the page
    plain = drawing_svg(None, [Mark(1, 0, 0)], "t", note="builtin:plate has no mesh", unplaced=1)
    assert 'class="part"' not in plain and "builtin:plate has no mesh" in plain
    assert "1 not placed on the part" in plain


async def test_the_part_and_last_part_drawings_over_the_api(tmp_path):
    UserStore.in_data_dir(tmp_path).add("olga", Role.OPERATOR, PASSWORD)
    recipe = load_recipe(DEMO)
    store = ResultStore(tmp_path / "store")
    store.open()
    pid = store.begin_part(7, recipe.id, recipe.name, recipe.version)
    defects = [
        Defect(0, "dark", 40, 12.0, (10.0, 10.0), (20.0, 30.0, 8.0)),
        Defect(1, "dark", 35, 11.0, (12.0, 10.0), (20.2, 30.1, 8.0), merged_into=0),
        Defect(1, "bright", 20, 9.0, (50.0, 60.0), None),
        Defect(2, "bright", 25, 9.0, (70.0, 60.0), (-35.0, -10.0, 8.0)),
    ]
    first = store.add_defect(pid, None, defects[0])
    store.add_defect(pid, None, defects[1], merged_into=first)
    store.add_defect(pid, None, defects[2])
    store.add_defect(pid, None, defects[3])
    store.finish_part(pid, Verdict.NOK, "3 defects", 2.0)
    _, ctl = make()
    ctl.status.record_result(
        PartResult(7, recipe.id, Verdict.NOK, "3 defects", 2.0, 1.0, defects=tuple(defects))
    )
    hmi = HmiServer(ctl, tmp_path, DEVICES, store=store, recipes=RecipeBook({recipe.id: recipe}))
    await hmi.start()
    try:
        async with client(Rig(hmi, None, ctl, FakeTime()), "olga") as c:
            for path in (f"/api/parts/{pid}/drawing.svg", "/api/parts/last/drawing.svg"):
                r = await c.get(path)
                assert r.status == 200 and r.content_type == "image/svg+xml"
                svg = await r.text()
                assert 'class="part"' in svg and "top view of emblem.ply" in svg
                # the merged repeat is not drawn; the unplaced one is counted, not invented
                assert re.findall(r'data-n="(\d+)"', svg) == ["1", "4"]
                assert "2 defect place(s) · 1 not placed on the part" in svg
            assert len(hmi.drawings._by_key) == 1  # one mesh, drawn once
            r = await c.get(f"/api/recipes/{recipe.id}/drawing.svg")
            assert r.status == 200 and 'class="part"' in await r.text()
            r = await c.get("/api/recipes/5/drawing.svg")
            assert "recipe 5 is not in this cell's book" in await r.text()
            assert (await c.get("/api/parts/999/drawing.svg")).status == 404
        async with client(Rig(hmi, None, ctl, FakeTime())) as anonymous:
            assert (await anonymous.get(f"/api/parts/{pid}/drawing.svg")).status == 401
    finally:
        await hmi.close()
        store.close()
