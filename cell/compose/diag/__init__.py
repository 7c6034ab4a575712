"""Shift diagnostics that render with the camera twin (``cell diag``; docs/shift.md): part of
the composition root because they load the twin (sim.camera) beside the cell's own modules.

- :mod:`cell.compose.diag.nominal_render`: a part's captures rendered at the nominal placement,
  golden and with its seeded defects (the renders the others share).
- :mod:`cell.compose.diag.defect_signal`: ``cell diag defect-signal``.
- :mod:`cell.compose.diag.escape_audit`: ``cell diag escape-audit``.
- :mod:`cell.compose.diag.coverage_audit`: ``cell diag coverage-audit``.
- :mod:`cell.compose.diag.pattern_phase`: ``cell diag pattern-phase``.

The diagnostics that only read stored results and golden data live in :mod:`cell.results`
(``band_sweep``, ``phase_split``, ``teach_size``); all of them read a shift's folder through
:mod:`cell.results.shift_run`.
"""
