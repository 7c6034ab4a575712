"""The parts a line carries and the ground-truth record kept for each of them.

A manifest is a JSON list of parts, ``[{"serial": 7, "recipe_id": 2, "truth": {...}}, ...]``;
``truth`` is opaque to the line (e.g. ``{"defect": "crater"}``) and is copied into the log so a
study can compare the cell's verdict with what the part really was.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

Bin = Literal["ok", "reject"]
CellVerdict = Literal["OK", "NOK", "INCOMPLETE", "INVALID"]

MAX_SERIAL = 0xFFFFFFFF
MAX_RECIPE = 0xFFFF


@dataclass(frozen=True)
class Part:
    serial: int
    recipe_id: int
    truth: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 <= self.serial <= MAX_SERIAL:
            raise ValueError(f"part serial must be a uint32, got {self.serial}")
        if not 0 <= self.recipe_id <= MAX_RECIPE:
            raise ValueError(f"recipe id must be a uint16, got {self.recipe_id}")


@dataclass
class PartRecord:
    """Ground truth for one part: where it went and what the cell said. Times are line-clock s.

    ``result`` is what the cell gave (None when it gave nothing); ``reason`` says why a part was
    diverted other than by the cell's verdict (``"timeout"``, ``"estop"``, ...). ``bin`` is None
    until the part has passed the reject gate.
    """

    serial: int
    recipe_id: int
    truth: dict[str, Any]
    t_fed_s: float
    t_in_s: float | None = None
    t_request_s: float | None = None
    t_result_s: float | None = None
    t_out_s: float | None = None
    result: CellVerdict | None = None
    reason: str | None = None
    bin: Bin | None = None
    cell_cycle_ms: int | None = None

    @property
    def goes_to(self) -> Bin:
        """The gate position for this part: only a clean OK reaches the ok bin."""
        return "ok" if self.result == "OK" and self.reason is None else "reject"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def part_from_json(item: Any, default_recipe_id: int) -> Part:
    if not isinstance(item, dict) or "serial" not in item:
        raise ValueError(f"a manifest part is an object with a serial, got {item!r}")
    truth = item.get("truth", {})
    if not isinstance(truth, dict):
        raise ValueError(f"part {item['serial']}: truth must be an object, got {truth!r}")
    return Part(int(item["serial"]), int(item.get("recipe_id", default_recipe_id)), dict(truth))


def load_manifest(path: str | Path, default_recipe_id: int = 1) -> list[Part]:
    """Parts from a manifest file (see the module docstring)."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, list):
        raise ValueError(f"{path}: a manifest is a JSON list of parts")
    return [part_from_json(item, default_recipe_id) for item in data]
