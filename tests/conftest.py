"""Test configuration: with ``CI`` set the property tests run derandomised (reproducible);
``make test`` and ``.ci/run`` set ``CI=1`` themselves, so a CI run does not depend on its
runner setting it. A bare ``pytest`` keeps exploring new examples."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)


def pytest_sessionstart(session) -> None:  # noqa: ANN001
    """Compile the numerical core once, in the controlling process, before any worker
    starts: on a fresh clone numba's cache is empty, and every test process and every
    campaign worker it spawns before the cache exists would compile it again (about a
    minute each). Workers (``workerinput``) skip this; so does a run with ``-p no:xdist``
    that only collects."""
    if hasattr(session.config, "workerinput") or session.config.option.collectonly:
        return
    from flexlv.flight.simulate import SimulationOptions, simulate
    from flexlv.model.prepared import prepare_vehicle

    vehicle = prepare_vehicle("falcon9")
    for rigid in (False, True):  # the flexible and the rigid specialisations
        simulate(vehicle, SimulationOptions(t_final=0.5, rigid=rigid))
if os.environ.get("CI"):
    settings.load_profile("ci")


#: The longest test files, longest first (worker time measured 2026-12-18 on 2 cores:
#: about 240, 180, 150, 150, 115, 90 and 60 s; the four added 2026-12-20 about 60, 45, 40
#: and 25 s; the four of 2026-12-23 about 35, 30, 25 and 20 s); any other file follows in
#: its usual order.
LONG_FILES = ("tests/acceptance/test_own_filter_vehicle.py", "tests/acceptance/test_verdicts.py",
              "tests/studies/test_study.py", "tests/campaigns/test_campaign.py",
              "tests/studies/test_study_titan2.py", "tests/campaigns/test_network_security.py",
              "tests/flight/test_disturbances.py", "tests/acceptance/test_neutral_roots.py",
              "tests/studies/test_design.py", "tests/control/test_stability.py",
              "tests/campaigns/test_faults.py", "tests/acceptance/test_drift_vehicle.py",
              "tests/studies/test_time_margins.py", "tests/campaigns/test_threshold_oracle.py",
              "tests/edges/test_rigid_loop_warning.py")


def pytest_collection_modifyitems(config, items) -> None:  # noqa: ANN001
    """The long files first, longest first, so that the two ``make test`` workers
    (``--dist loadfile``, which hands out files in collection order) start on them and
    finish on the short ones, instead of one worker starting a several-minute file near
    the end while the other waits (longest-processing-time-first scheduling)."""
    def rank(item) -> int:  # noqa: ANN001
        path = item.nodeid.split("::")[0]
        return LONG_FILES.index(path) if path in LONG_FILES else len(LONG_FILES)

    items.sort(key=rank)  # stable: each file keeps its order, the rest theirs
