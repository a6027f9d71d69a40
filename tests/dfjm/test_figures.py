"""Time plots draw every distinct curve once and name coinciding ones together (real runs)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from pyco.dfjm.figures import merged_curves, time_plot  # noqa: E402
from pyco.dfjm.scenario import Scenario  # noqa: E402
from pyco.runners import run_many  # noqa: E402

D = {"k1": 360.961, "k2": 940.895, "k3": 264.895, "k4": 12.5703}  # README's FBL point D


def _runs():
    fbl = Scenario(controller="fbl", stop_time=0.3)
    other = dict(D, k4=20.0)
    specs = [fbl.spec(D, tag="A", keep_data=True), fbl.spec(other, tag="B", keep_data=True),
             fbl.spec(D, tag="C", keep_data=True), Scenario(controller="none", stop_time=0.3).spec({}, keep_data=True)]
    return run_many(specs, progress=False)


def test_a_design_that_is_two_points_is_one_curve_named_for_both(tmp_path):
    """A = C (one design found as two points) was drawn twice, C's line hiding A's and A's legend
    colour nowhere on the plot."""
    runs = _runs()
    labels = ["A", "B", "C", "u = 0"]
    curves = merged_curves(runs, labels, "theta")
    assert [names for names, *_ in curves] == [["A", "C"], ["B"], ["u = 0"]]
    assert [index for *_, index in curves] == [0, 1, 3]  # colours stay with their first result
    # a design that differs is a curve of its own, in every signal
    assert [names for names, *_ in merged_curves(runs[:2], labels[:2], "u")] == [["A"], ["B"]]
    time_plot(runs, ["u", "theta"], labels, "test", tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 10_000
