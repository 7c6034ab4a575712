"""The cell's OPC UA face for the line's SCADA and MES (docs/opcua.md): the PackML object of
OPC 30050 as far as the cell needs it, on the controller's public interface.

Its own package: it talks to the cell only through
:meth:`~cell.controller.CellController.request`, the status store it reads and subscribes to, and
:mod:`cell.packml` for which commands a state accepts; it is a second source of truth for
nothing.

- :mod:`cell.opcua.server`: the asyncua server, the address space and its publishing.
- :mod:`cell.opcua.spec`: OPC 30050's NodeSet2 (shipped in ``nodesets/``), its states and
  transitions, the PackMLBaseObjectType instance.
- :mod:`cell.opcua.state_machine`: the Part 16 state machines and their transition events.
- :mod:`cell.opcua.methods`: the commands and SetUnitMode/SetMachSpeed/SetParameter/SetProduct.
- :mod:`cell.opcua.admin`: the Admin times, counts and alarm records.
- :mod:`cell.opcua.packml_model`: the PackML names, commands and transitions it serves.
- :mod:`cell.opcua.conditions`: the store's alarms as Part 9 condition instances (Acknowledge,
  Confirm, AddComment, shelving, ConditionRefresh) and their events.
- :mod:`cell.opcua.auth`: who may call methods (the HMI's user store and roles).
- :mod:`cell.opcua.certs`: the self-signed certificate of the secure endpoint.
- :mod:`cell.opcua.bench`: how fast a state change reaches a subscribed client.
"""

from __future__ import annotations

from cell.opcua.auth import Authenticator, Rights, hmi_authenticator
from cell.opcua.server import NAMESPACE, OpcUaServer

__all__ = ["NAMESPACE", "Authenticator", "OpcUaServer", "Rights", "hmi_authenticator"]
