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


def test_the_papers_designs_are_dashed_in_the_colour_of_ours_and_named_so(tmp_path):
    """Figs. 8-12 drew only our A-D: a result can now share a colour with another and be dashed,
    and its legend name is its own ("(paper, re-simulated)")."""
    import matplotlib.pyplot as plt

    runs = _runs()
    labels = ["A (ours)", "A (paper, re-simulated)", "u = 0"]  # run 1 (another k4) stands for the paper's A
    drawn = []
    real_plot = plt.Axes.plot

    def spy(self, *args, **kwargs):
        lines = real_plot(self, *args, **kwargs)
        if kwargs.get("label"):
            drawn.append((kwargs["label"], lines[0].get_color(), lines[0].get_linestyle()))
        return lines

    plt.Axes.plot = spy
    try:
        entries = time_plot([runs[0], runs[1], runs[3]], ["theta"], labels, "test", tmp_path / "f.png",
                            colours=["C0", "C0", "0.35"], dashed=[False, True, False],
                            legend_title="solid: ours; dashed: the paper's")
    finally:
        plt.Axes.plot = real_plot
    assert entries == labels
    styles = {label: (colour, style) for label, colour, style in drawn}
    assert styles == {"A (ours)": ("C0", "-"), "A (paper, re-simulated)": ("C0", "--"), "u = 0": ("0.35", "-")}


def test_a_diverging_run_turns_the_axis_symlog_and_a_log_panel_keeps_every_peak():
    """A run that stopped at 1e2 beside finished runs within 0.05 squashed them to a line: the axis
    is linear over the finished runs' range and logarithmic beyond."""
    import matplotlib.pyplot as plt

    from pyco.dfjm.figures import LOG_DECADES, _y_axis

    fig, ax = plt.subplots()
    note = _y_axis(ax, [(-0.017, 0.05)], [(-0.017, 0.05), (-100.0, 11.0)], log=False, peak=0.05)
    assert ax.get_yscale() == "symlog" and "linear within ±0.055" in note
    assert ax.get_ylim()[0] <= -100 and ax.get_ylim()[1] >= 11
    fig2, ax2 = plt.subplots()  # nothing far: a plain linear axis over every run
    assert _y_axis(ax2, [(-0.017, 0.05)], [(-0.017, 0.05), (-0.1, 0.08)], log=False, peak=0.05) is None
    assert ax2.get_yscale() == "linear" and ax2.get_ylim()[0] < -0.1
    fig3, ax3 = plt.subplots()
    _y_axis(ax3, [(0.0, 4e3)], [(0.0, 4e3), (0.0, 1.5e6)], log=True, peak=4e3)
    assert ax3.get_yscale() == "log" and ax3.get_ylim() == (4e3 * 10.0 ** -LOG_DECADES, 1.5e6 * 3)
    plt.close("all")
