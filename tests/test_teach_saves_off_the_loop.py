"""A teach saves its golden set off the event loop (H1): on the running cell (``cell run
--hmi``) the teach runs on the controller's loop, and the save (compressing each capture's
model) held that loop 17 s at load 10 after the parts were taught: no scan read the PLC, its
heartbeat watch then judged a stale count, nothing answered the HMI."""

from __future__ import annotations

import asyncio
import threading

import numpy as np
from test_teach_blank_frames import lit, teacher

from cell.cycle import PartInfo
from cell.recipe import golden as golden_mod
from cell.recipe.teach import TAUGHT


async def test_the_loop_runs_while_the_golden_set_is_saved(tmp_path, monkeypatch):
    rec, t = teacher(tmp_path, [lit(s) for s in range(4)])
    for serial in (1, 2):
        assert (await t.inspect(PartInfo(serial, rec.id))).reason == TAUGHT
    saving, loop_ran = threading.Event(), threading.Event()
    real_save = golden_mod.save

    def save(*args, **kwargs):  # type: ignore[no-untyped-def]
        saving.set()
        # a save on the loop would wait here in vain: the tick below could not run
        assert loop_ran.wait(10.0), "the event loop did not run while the golden set was saved"
        return real_save(*args, **kwargs)

    monkeypatch.setattr(golden_mod, "save", save)

    async def tick() -> None:  # the loop, once the save has begun
        for _ in range(2000):
            if saving.is_set():
                loop_ran.set()
                return
            await asyncio.sleep(0.005)

    ticker = asyncio.create_task(tick())
    golden = await t.golden(tmp_path / "g")
    await ticker
    assert (tmp_path / "g" / "manifest.json").is_file()
    assert [m.samples for m in golden.models] == [2, 2]
    assert all(np.isfinite(m.mean).all() for m in golden.models)
