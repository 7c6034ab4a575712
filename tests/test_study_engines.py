"""The engine registry: names, lazy import, clear errors."""

from __future__ import annotations

import pytest

from sim.camera import engines


def test_known_names() -> None:
    assert set(engines.engine_names()) == {"gl", "numpy", "mitsuba"}


def test_unknown_engine_names_the_choices() -> None:
    with pytest.raises(ValueError, match=r"unknown camera engine 'povray'.*gl, numpy, mitsuba"):
        engines.get_engine("povray")


def test_unknown_quality_is_refused_before_import() -> None:
    with pytest.raises(ValueError, match="unknown quality preset"):
        engines.get_engine("numpy", quality="ultra")
