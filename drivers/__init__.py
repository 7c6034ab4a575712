"""Real device drivers. Each implements one protocol of :mod:`cell.hal` and depends on nothing
else of the controller; blocking SDKs stay inside their driver."""
