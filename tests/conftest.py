"""Test-suite configuration shared by every test module.

Hypothesis: under CI (``CI`` set, as `.ci/run` runs) examples are derandomized, so a CI
run is reproducible and a landing never depends on which examples a random draw found;
developers' runs stay random and keep exploring (failures found there get fixed and
pinned as explicit tests).
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
