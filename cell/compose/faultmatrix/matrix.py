"""The whole matrix: teach once, then every (fault, phase) row in one running cell, rebuilt
where a row leaves it unable to inspect (that row is reported as not recovered)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from .rig import MatrixCell, RigError, defective_part, teach_once, write_config
from .runner import RowResult, run_row
from .scenarios import Fault

log = logging.getLogger(__name__)
CAPTURES = 2  # the matrix recipe's captures (rig.write_config)


async def run_matrix(
    work: Path,
    rows: list[tuple[Fault, str]],
    runs: int = 1,
    progress: Any = None,
    robot_host: str = "127.0.0.81",
) -> list[RowResult]:
    config = write_config(work, robot_host=robot_host)
    await teach_once(config)
    results: list[RowResult] = []
    cell: MatrixCell | None = None
    try:
        for fault, phase in rows:
            for _ in range(runs):
                if cell is None:
                    await teach_once(config)  # again if the renderer changed (stale golden set)
                    cell = MatrixCell(config)
                    await cell.__aenter__()
                    truth = await defective_part(cell, work)
                try:
                    r = await asyncio.wait_for(run_row(cell, fault, phase, CAPTURES, truth), 300)
                except TimeoutError:
                    r = RowResult(fault.key, fault.device, fault.text, phase)
                    r.problems.append("row did not end within 300 s")
                results.append(r)
                if progress is not None:
                    progress(r)
                if r.problems or not r.next_ok:
                    # this cell did not come back: a fresh one for the next row
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(cell.__aexit__(None, None, None), 120)
                    cell = None
    finally:
        if cell is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(cell.__aexit__(None, None, None), 120)
    return results


def save(results: list[RowResult], path: Path, meta: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"meta": meta, "rows": [asdict(r) for r in results]}
    path.write_text(json.dumps(doc, indent=1))


def machine_meta(started: float) -> dict[str, Any]:
    load = os.getloadavg()
    return {
        "finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "wall_s": round(time.monotonic() - started, 1),
        "cpus": os.cpu_count(),
        "load_1_5_15": [round(v, 2) for v in load],
    }


__all__ = ["RigError", "machine_meta", "run_matrix", "save"]
