"""The simulated twins: behaving simulations of every device, speaking the real wire where the
device has one. They depend only on :mod:`cell.hal`, :mod:`cell.protocols`, :mod:`cell.patterns`
and :mod:`cell.clock`."""
