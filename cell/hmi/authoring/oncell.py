"""What the authoring pages do on the cell: teach a version's golden data (through the running
controller where ``cell run`` serves the pages, :mod:`cell.compose.live_teach`; else ``cell
teach`` on the pages' own cell) and activate a version (swapped into the running cell,
:mod:`cell.recipe.activation`; else the pointer the cell reads when it builds)."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from cell.hmi.authoring.checker import Checker
from cell.hmi.authoring.errors import AuthoringError
from cell.hmi.authoring.jobs import Job, Jobs, cell_command, last_json
from cell.hmi.server import LiveTeachFn
from cell.recipe import versions
from cell.recipe.activation import ActivationRefused, LiveActivation

RUNNABLE_STATES = ("IDLE", "STOPPED")
MAX_TEACH_PARTS = 200


class OnCell:
    """Teach and activate, for :class:`cell.hmi.authoring.service.Authoring`."""

    data_dir: Path
    jobs: Jobs
    checker: Checker
    live_teach: LiveTeachFn | None

    def _cell_args(self) -> list[str]:
        raise NotImplementedError

    def start_teach(self, name: str, n: int, parts: Any) -> Job:
        if self.jobs.busy() is not None:
            raise AuthoringError("a plan or teach is running; wait for it or cancel it", 409)
        path = versions.version_path(self.data_dir, name, n)
        if (
            not isinstance(parts, int)
            or isinstance(parts, bool)
            or not 2 <= parts <= MAX_TEACH_PARTS
        ):
            raise AuthoringError(f"parts: a whole number of good parts, 2 to {MAX_TEACH_PARTS}")
        folder = versions.folder(self.data_dir, name) / ".teach"
        if self.live_teach is not None:
            return self._teach_live(name, path, parts, folder)
        argv = cell_command(
            "teach", "--recipe", str(path), "--parts", str(parts), *self._cell_args()
        )

        def line(job: Job, text: str) -> None:
            if text.startswith("teach ") and "/" in text:
                k, total = text.split()[1].split("/")
                job.progress = int(k) / int(total)
                job.message = f"taught {k} of {total} parts"

        def done(job: Job, last: str) -> None:
            job.result = last_json(last)

        job = self.jobs.start("teach", name, argv, folder, line, done)
        job.message = "starting the cell's devices"
        return job

    def _teach_live(self, name: str, path: Path, parts: int, folder: Path) -> Job:
        """The teach through the running cell's controller (cell.compose.live_teach)."""
        teach = self.live_teach
        assert teach is not None

        async def work(job: Job) -> dict[str, Any]:
            def progress(k: int, total: int) -> None:
                job.progress, job.message = k / total, f"taught {k} of {total} parts"

            return await teach(path, parts, progress)

        job = self.jobs.start_task("teach", name, folder, work)
        job.message = "teaching on the running cell"
        return job

    async def activate(
        self,
        name: str,
        n: int,
        state_now: Callable[[], str],
        live: LiveActivation | None = None,
        alarms_now: Callable[[], list[str]] = list,
    ) -> dict[str, Any]:
        """Make version ``n`` the one the cell runs. With ``live`` (the HMI of ``cell run``) the
        running controller's book swaps to it (:mod:`cell.recipe.activation`), the pointer
        written in the same step; without, the pointer alone (read when the cell next builds).
        ``state_now`` is asked before and once more just before the swap; a refusal for the
        cell's state names the cell's active alarms (``alarms_now``: why it aborted, say)."""
        state = state_now()
        if state not in RUNNABLE_STATES:
            alarms = alarms_now()
            raise AuthoringError(
                f"the cell is {state}{_because(alarms)}: activate a recipe only while it is "
                "IDLE or STOPPED",
                409,
                alarms=alarms,
            )
        path = versions.version_path(self.data_dir, name, n)
        check = await self.checker.check({"path": str(path), "golden": True})
        if not check["ok"]:
            raise AuthoringError(f"{name} v{n} would not run on the cell", 409, check=check)
        rid = check["recipe"]["id"]
        for other, m in versions.active(self.data_dir).items():
            if other == name:
                continue
            theirs = yaml.safe_load(versions.version_path(self.data_dir, other, m).read_text())
            if theirs.get("id") == rid:
                raise AuthoringError(f"recipe id {rid} is already the active {other} v{m}", 409)
        previous = versions.active(self.data_dir).get(name)

        def gate() -> str | None:  # on the loop, right before the swap
            now = state_now()
            if now not in RUNNABLE_STATES:
                return (
                    f"the cell left IDLE/STOPPED (it is {now}{_because(alarms_now())}) while "
                    f"{name} v{n} was prepared"
                )
            versions.activate(self.data_dir, name, n)
            return None

        out: dict[str, Any] = {"live": False}
        if live is None:
            versions.activate(self.data_dir, name, n)
        else:
            try:
                out = (await live.activate(path, gate)).to_dict()
            except ActivationRefused as exc:
                raise AuthoringError(f"{exc}; nothing changed", 409) from exc
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        return {
            "name": name, "version": n, "previous": previous, "sha256": digest, "id": rid, **out
        }  # fmt: skip


def _because(alarms: list[str]) -> str:
    """`` (ALARM: text; ...)`` for a refusal's message, or nothing without alarms."""
    return f" ({'; '.join(alarms)})" if alarms else ""
