"""The line PLC twin: the line logic as a clock-driven scan (:mod:`.line`) served over Modbus TCP
(:mod:`.server`), with ``cell twin plc`` in :mod:`.standalone`."""

from .line import Line, LineConfig, Phase, judge
from .parts import Part, PartRecord, load_manifest
from .server import FAULT_NAMES, PlcTwin, WireFaults

__all__ = [
    "FAULT_NAMES",
    "Line",
    "LineConfig",
    "Part",
    "PartRecord",
    "Phase",
    "PlcTwin",
    "WireFaults",
    "judge",
    "load_manifest",
]
