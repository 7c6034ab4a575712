"""The part drawings (:mod:`cell.hmi.drawing`) as SVG: a recipe's part, a stored part with its
defects, the last part with the defects the status store has for it (so a cell without a results
store shows them too). The part's mesh is found through the cell's recipe book, drawn once in a
worker thread (never inside the scan), then cached."""

from __future__ import annotations

import asyncio
from collections.abc import Iterable
from typing import TYPE_CHECKING

from aiohttp import web

from cell.hmi.drawing import Mark, Outline, drawing_svg
from cell.hmi.server import needs, refuse
from cell.hmi.users import Right

if TYPE_CHECKING:
    from cell.hmi.server import HmiServer

_Place = tuple[float, float, float] | None


def marks_of(defects: Iterable[tuple[_Place, bool]]) -> tuple[list[Mark], int]:
    """Marks for the distinct defects (numbered as the part page lists all defects, from 1) and
    how many distinct ones have no place on the part."""
    marks, unplaced = [], 0
    for i, (point, distinct) in enumerate(defects):
        if not distinct:
            continue
        if point is None:
            unplaced += 1
        else:
            marks.append(Mark(i + 1, point[0], point[1]))
    return marks, unplaced


async def outline_for(hmi: HmiServer, recipe_id: int) -> tuple[Outline | None, str]:
    """The recipe's part outline, or None and why there is none."""
    if hmi.recipes is None:
        return None, "no recipe book in this HMI: a plain frame, not the part"
    recipe = hmi.recipes.get(recipe_id)
    if recipe is None:
        return None, f"recipe {recipe_id} is not in this cell's book: a plain frame"
    if recipe.part.mesh.startswith("builtin:"):
        return None, f"{recipe.part.mesh} has no mesh file to draw: a plain frame"
    from cell.planning.rig import mesh_path

    try:
        path = mesh_path(recipe)
        return await asyncio.to_thread(hmi.drawings.get, path), ""
    except (OSError, ValueError) as exc:
        return None, f"cannot draw the part ({exc}): a plain frame"


def _svg(text: str) -> web.Response:
    return web.Response(text=text, content_type="image/svg+xml")


def add_routes(app: web.Application, hmi: HmiServer) -> None:
    @needs(Right.VIEW)
    async def recipe_drawing(request: web.Request) -> web.StreamResponse:
        rid = int(request.match_info["id"])
        outline, note = await outline_for(hmi, rid)
        return _svg(drawing_svg(outline, [], f"recipe {rid}", note))

    async def stored_part(pid: int) -> web.StreamResponse:
        store = hmi.results.store
        row = None if store is None else next((r for r in store.parts() if r.id == pid), None)
        if store is None or row is None:
            return refuse(404, f"no part {pid} in the results store")
        defects = store.defects_of(pid)
        marks, unplaced = marks_of((d.point_mm, d.merged_into is None) for d in defects)
        outline, note = await outline_for(hmi, row.recipe_id)
        title = f"part {pid} (serial {row.serial})"
        return _svg(drawing_svg(outline, marks, title, note, unplaced))

    @needs(Right.VIEW)
    async def part_drawing(request: web.Request) -> web.StreamResponse:
        return await stored_part(int(request.match_info["id"]))

    @needs(Right.VIEW)
    async def last_drawing(request: web.Request) -> web.StreamResponse:
        """The last part as the overview shows it: the store's record of its serial where there
        is one (the same defects as its part page), else the status store's result."""
        last = hmi.status.snapshot().last_result
        if last is None:
            return refuse(404, "no part has been inspected in this run")
        stored = hmi.results.latest_of_serial(last.serial)
        if stored is not None:
            return await stored_part(int(stored["part"]["id"]))
        marks, unplaced = marks_of((d.point_mm, d.distinct) for d in last.defects)
        outline, note = await outline_for(hmi, last.recipe_id)
        title = f"serial {last.serial}, {last.verdict.value}"
        return _svg(drawing_svg(outline, marks, title, note, unplaced))

    app.router.add_get("/api/recipes/{id:\\d+}/drawing.svg", recipe_drawing)
    app.router.add_get("/api/parts/{id:\\d+}/drawing.svg", part_drawing)
    app.router.add_get("/api/parts/last/drawing.svg", last_drawing)
