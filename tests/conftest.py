"""Test configuration: with ``CI`` set the property tests run derandomised (reproducible);
``make test`` and ``.ci/run`` set ``CI=1`` themselves, so a CI run does not depend on its
runner setting it. A bare ``pytest`` keeps exploring new examples."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_collection_modifyitems(config, items) -> None:  # noqa: ANN001
    """Files holding slow-marked tests first (most slow tests first, otherwise in their
    usual order), so that the two ``make test`` workers (``--dist loadfile``, which hands
    out files in collection order) start on the long acceptance tests and finish on the
    short ones, instead of one worker starting a several-minute file near the end."""
    weight: dict[str, int] = {}
    for item in items:
        weight.setdefault(item.nodeid.split("::")[0], 0)
        if item.get_closest_marker("slow") is not None:
            weight[item.nodeid.split("::")[0]] += 1
    order = {f: i for i, f in enumerate(weight)}
    items.sort(key=lambda it: (-weight[it.nodeid.split("::")[0]],
                               order[it.nodeid.split("::")[0]]))
