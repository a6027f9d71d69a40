"""Time plots draw every distinct run once and name coinciding ones together (real runs)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from pyco.dfjm.figures import merged_curves, time_plot  # noqa: E402
from pyco.dfjm.scenario import Scenario  # noqa: E402
from pyco.runners import run_many  # noqa: E402

D = {"k1": 360.961, "k2": 940.895, "k3": 264.895, "k4": 12.5703}  # README's FBL point D


def _runs():
    fbl = Scenario(controller="fbl", stop_time=0.3)
    specs = [fbl.spec(D, tag="A", keep_data=True), fbl.spec(dict(D, k4=20.0), tag="B", keep_data=True),
             fbl.spec(D, tag="C", keep_data=True), Scenario(controller="none", stop_time=0.3).spec({}, keep_data=True)]
    return run_many(specs, progress=False)


def test_a_design_that_is_two_points_is_one_curve_named_for_both(tmp_path):
    """A = C (one design found as two points) was drawn twice, C's line hiding A's and A's legend
    colour nowhere on the plot."""
    runs = _runs()
    labels = ["A", "B", "C", "u = 0"]
    assert merged_curves(runs, labels, ["theta", "u"]) == [(["A", "C"], 0), (["B"], 1), (["u = 0"], 3)]
    entries = time_plot(runs, ["u", "theta"], labels, "test", tmp_path / "f.png")
    assert entries == ["A = C", "B", "u = 0"] and (tmp_path / "f.png").stat().st_size > 10_000


def test_results_equal_in_one_signal_only_stay_apart():
    """Merging is decided over every signal drawn: u = 0 and a controlled run share no curve, but two
    runs equal in theta and not in u must keep two entries (one legend for all rows)."""
    runs = _runs()
    a, b = runs[0], runs[1]
    b.data["theta"] = a.data["theta"].to_numpy()  # the same theta, another u
    assert merged_curves([a, b], ["A", "B"], ["theta"]) == [(["A", "B"], 0)]
    assert merged_curves([a, b], ["A", "B"], ["theta", "u"]) == [(["A"], 0), (["B"], 1)]
