"""A public campaign function's count arguments are refused with their name (issue 30,
item 6): ``workers="2"`` gives "workers: expected an integer >= 1, got '2'" as a
FlexlvInputError, before any vehicle is prepared or any run flies, not a TypeError from
the worker pool."""

from __future__ import annotations

import pytest

import flexlv
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.errors import FlexlvInputError
from flexlv.validation import count_argument


@pytest.mark.parametrize("value", ["2", 0, -1, 2.0, True, None])
def test_run_campaign_names_a_bad_worker_count(value, tmp_path) -> None:
    spec = CampaignSpec(runs=2, seed=0, dispersions=paper_dispersions(0.1))
    store = tmp_path / "x.sqlite"
    with pytest.raises(FlexlvInputError, match=r"^workers: expected an integer >= 1, got "):
        flexlv.run_campaign(spec, store, workers=value)
    assert not store.exists()  # refused before the store is made


def test_robustness_names_its_counts() -> None:
    with pytest.raises(FlexlvInputError, match="^workers: .* got '2'"):
        flexlv.robustness_threshold(workers="2")
    with pytest.raises(FlexlvInputError, match="^runs_per_level: expected an integer >= 0"):
        flexlv.robustness_threshold(runs_per_level=-1)


def test_count_argument_accepts_integers_only() -> None:
    import numpy as np

    assert count_argument(np.int64(3), "n") == 3 and count_argument(0, "n", minimum=0) == 0
    with pytest.raises(FlexlvInputError, match="^n: expected an integer >= 1, got 0$"):
        count_argument(0, "n")
