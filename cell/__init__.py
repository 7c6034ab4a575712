"""The inspection-cell controller: device protocols, state machine, recipe engine, CLI."""

__version__ = "0.1.0"
