"""The example notebook (docs/examples/flexlv_tour.ipynb) runs from top to bottom in a
fresh kernel (issue 16): the paper study in brief and a user's own vehicle; what it prints
is what README.md states for those cells."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "docs" / "examples" / "flexlv_tour.ipynb"


@pytest.fixture(scope="module")
def printed() -> dict[str, object]:
    """The last expression each code cell shows, by the cell's first source line."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert sum(c.cell_type == "code" for c in nb.cells) >= 8
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()  # raises CellExecutionError naming the cell on any exception
    out = {}
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        text = [o["data"]["text/plain"] for o in c.get("outputs", [])
                if o.get("output_type") == "execute_result"]
        out[c.source.splitlines()[-1]] = text[-1] if text else None
    return out


def shown(printed: dict[str, object], last_line: str) -> str:
    (text,) = [v for k, v in printed.items() if k.startswith(last_line)]
    assert text is not None, last_line
    return text


def test_the_example_notebook_runs_and_shows_the_readme_outcomes(printed) -> None:
    # the 60-s elliptic flight and the heavy vehicle's 30-s flight end ok (README:
    # "heavy ... nominal ... ok"); the notch loop's flexible closed loop is stable
    status, _ = ast.literal_eval(shown(printed, "flight.status, flight.summary()"))
    assert status == "ok"
    assert ast.literal_eval(shown(printed, "heavy.name, h.status")) == ("heavy_1hz", "ok")
    text = shown(printed, "rec = loops.margins_record()")
    assert text.startswith("(True,"), text
    assert "delta_e_rad" in shown(printed, "sys.input_labels")


@pytest.mark.calibration
def test_the_notebook_shows_the_papers_design_point_gain(printed) -> None:
    # README: lin.design_point()["flexible"]["gain"] is -0.01423 rad/deg (paper: -0.0142).
    # The paper prints 3 significant figures: agreement to its half unit, 5e-5 rad/deg.
    # Calibration: the modal gains were fitted to the paper TF's residues (README table).
    text = shown(printed, "dp = lin.design_point()")
    t_s, gain = (float(v) for v in text.strip("()").split(","))
    assert gain == pytest.approx(-0.0142, abs=5e-5)
    assert 0.0 < t_s < 165.0
