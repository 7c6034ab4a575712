"""Recipe authoring in the browser (docs/recipe-authoring.md): from a part's mesh to a planned,
checked, versioned, taught and activated recipe, for engineers.

- :mod:`cell.hmi.authoring.routes`: the page and the JSON API (engineer role, 403 otherwise).
- :mod:`cell.hmi.authoring.service`: recipes and versions, plan, check, save, teach, activate.
- :mod:`cell.hmi.authoring.uploads`: mesh uploads in pieces, the size limit, the mesh check.
- :mod:`cell.hmi.authoring.jobs`: ``cell plan`` and ``cell teach`` as background processes.
- :mod:`cell.hmi.authoring.checker`: ``cell recipe check`` kept loaded in a process beside.

Versions and the active pointer are :mod:`cell.recipe.versions` (the cell reads them when it
builds); the HMI reaches the composition root only through the ``cell`` command's processes.
"""

from __future__ import annotations

from cell.hmi.authoring.routes import add_routes

__all__ = ["add_routes"]
