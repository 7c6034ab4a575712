"""Hypothesis profiles for the fuzz tests.

``ci`` (the default, what ``make test`` runs): 100 examples a property (a few hundred a
parser), derandomized so that every CI run tries the same inputs. ``fuzz`` (``make fuzz``, ``HYPOTHESIS_PROFILE=fuzz``):
at least 10,000 examples a property, random, with its example database under ``.hypothesis/``
(git-ignored), so a failure ``make fuzz`` found is replayed first the next time. (Hypothesis
keeps no database for a derandomized profile: ``ci`` needs none, it tries the same inputs
every run; a failure it finds is turned into a plain regression test beside the parser's.)

No profile has a per-example deadline: timing is not what these tests judge (a busy 2-core
machine would make it flaky); a hang is caught by pytest-timeout instead. Each parser under test
is bounded by its input (a line, a packet, a document), never by a clock.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from hypothesis.database import DirectoryBasedExampleDatabase

DATABASE = DirectoryBasedExampleDatabase(
    Path(__file__).resolve().parents[2] / ".hypothesis" / "examples"
)
HERE = Path(__file__).resolve().parent
CI_EXAMPLES = 100
FUZZ_EXAMPLES = 10_000
FUZZ_TIMEOUT_S = 1800
"""pytest-timeout's limit for one property under ``fuzz`` (the suite's 120 s is for ``ci``)."""
_COMMON = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}

settings.register_profile(
    "ci", max_examples=CI_EXAMPLES, derandomize=True, database=None, **_COMMON
)
settings.register_profile(
    "fuzz",
    max_examples=FUZZ_EXAMPLES,
    derandomize=False,
    database=DATABASE,
    print_blob=True,
    **_COMMON,
)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    if PROFILE != "fuzz":
        return
    for item in items:
        if item.path.is_relative_to(HERE):
            item.add_marker(pytest.mark.timeout(FUZZ_TIMEOUT_S))
