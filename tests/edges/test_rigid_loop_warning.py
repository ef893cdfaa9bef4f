"""Issue 29 item 2: a filter that leaves the *rigid* flight loop unstable is said before
anything flies. The vehicle: the 1.1-Hz heavy test vehicle with its attitude and rate
gains doubled (rigid crossover about twice as high), where the built-in elliptic (the
Falcon 9 ratio 10/26.97 of the first mode, edge 2.56 rad/s) adds so much phase lag at
the crossover that the rigid loop is unstable from lift-off (the Saturn-V-class case of
the issue); unfiltered or with the notch the rigid loop is stable."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cli_helpers import run_in_process

HEAVY = Path(__file__).resolve().parents[1] / "data" / "heavy_1hz.toml"
WARNING = "leaves the rigid flight loop UNSTABLE"


@pytest.fixture(scope="module")
def fast_gains(tmp_path_factory) -> Path:
    def doubled(m: re.Match) -> str:
        return m.group(1) + "[" + ", ".join(f"{2.0 * float(x):.6g}"
                                            for x in m.group(2).split(",")) + "]"

    text = HEAVY.read_text()
    for key in ("attitude_gain_deg_per_rad", "rate_gain_deg_per_rad_s"):
        text = re.sub(rf"^({key} = )\[([^\]]*)\]", doubled, text, count=1, flags=re.M)
    path = tmp_path_factory.mktemp("fast") / "heavy_fast_gains.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_check_simulate_and_analyze_warn(fast_gains: Path, tmp_path: Path) -> None:
    code, out, err = run_in_process("check", "--vehicle", str(fast_gains))
    assert code == 0 and f"filter elliptic {WARNING}" in err and "filter notch " not in err
    code, out, err = run_in_process("simulate", "--vehicle", str(fast_gains), "--out",
                                    str(tmp_path / "sim"))
    assert code == 0 and f"filter elliptic {WARNING}" in err
    code, out, err = run_in_process("analyze", "--vehicle", str(fast_gains), "--no-flights",
                                    "--out", str(tmp_path / "an"))
    assert code == 0 and f"filter elliptic {WARNING}" in err


def test_falcon9_check_does_not_warn() -> None:
    code, out, err = run_in_process("check")
    assert code == 0 and WARNING not in err
    # each filter's verdict on the default requirements (the paper's notch meets 6 dB / 30
    # deg at every judged time, its elliptic has 14.7 deg at 120 s: docs/design.md; 121 s
    # before the calibrated aerodynamics, decision #85)
    assert "filter notch (declared, order 4): meets the default requirements" in out
    assert ("filter elliptic (declared, order 3): misses the default requirements: rigid "
            "phase margin [deg] 14.72 at 120 s") in out
    # and the propellant's implied specific impulse, which no engine has (decision #86)
    assert "implies an Isp of 494.8 s vacuum" in out and "warning: outside 200-470 s" in out
