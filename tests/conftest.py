"""Test configuration: with ``CI`` set the property tests run derandomised (reproducible);
``make test`` and ``.ci/run`` set ``CI=1`` themselves, so a CI run does not depend on its
runner setting it. A bare ``pytest`` keeps exploring new examples."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
