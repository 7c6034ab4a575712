"""Camera-twin engines by name, imported lazily.

``cell render``, the study and the trade-off benchmark pick an engine with a string
(``--engine gl``); only the chosen engine's heavy dependency (pyrender and EGL, Mitsuba and
Dr.Jit) is imported, so a machine without one of them can still run the others.
"""

from __future__ import annotations

import importlib
from typing import Any, Final

from sim.camera.quality import Quality, resolve
from sim.camera.scene import Engine

# name -> (module, class, what it is). The fast engines take a quality preset; Mitsuba takes a
# sample count per pixel (``spp``) instead.
ENGINES: Final[dict[str, tuple[str, str, str]]] = {
    "gl": ("sim.camera.gl_engine", "GlEngine", "pyrender + Cook-Torrance shader (fast engine)"),
    "numpy": ("sim.camera.numpy_engine", "NumpyEngine", "vectorised numpy reference"),
    "mitsuba": ("sim.camera.mitsuba_engine", "MitsubaEngine", "Mitsuba 3 ground truth"),
}
QUALITY_ENGINES: Final = ("gl", "numpy")


def engine_names() -> tuple[str, ...]:
    return tuple(ENGINES)


def get_engine(name: str, quality: str | Quality = "standard", **kwargs: Any) -> Engine:
    """Build the engine called ``name``.

    ``quality`` (a preset name or a :class:`Quality`) is passed to the fast engines ("gl",
    "numpy"); Mitsuba ignores it and takes ``spp=...`` from ``kwargs``. Other keyword arguments
    go to the engine's constructor as they are. Construction does no rendering.
    """
    try:
        module_name, class_name, _ = ENGINES[name]
    except KeyError:
        raise ValueError(
            f"unknown camera engine {name!r}; expected one of {', '.join(ENGINES)}"
        ) from None
    q = resolve(quality)  # validate the preset early, whichever engine
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise RuntimeError(f"camera engine {name!r} is not available: {exc}") from exc
    cls = getattr(module, class_name)
    if name in QUALITY_ENGINES:
        engine: Engine = cls(quality=q, **kwargs)
    else:
        engine = cls(**kwargs)
    return engine
