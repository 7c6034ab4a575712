"""The fault matrix (issue 19, docs/reliability.md): faults injected through the twins' fault
ports while the full simulated cell inspects, in every phase of the cycle, each judged (never OK,
nothing committed lost, the right alarm and state, recovery only by an operator's reset); and
the controller SIGKILLed during its shift. It builds the whole cell, so it lives in the
composition root.

- :mod:`.rig`: the cell it runs in (config, teach once, the part under test).
- :mod:`.phases`: where in the cycle a fault is injected.
- :mod:`.scenarios`: the faults, their injection and cause removal, what is expected.
- :mod:`.runner`: one row, judged; :mod:`.matrix`: all rows; :mod:`.table`: the doc's tables.
- :mod:`.kills`: ``cell run`` SIGKILLed and restarted.
"""
