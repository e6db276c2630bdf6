"""suite.png's data: each scene's outcome per method, and the order of the scene matrix."""

import numpy as np

from lce_ctrl.compare.suite_plots import outcome, outcome_matrix, plot_suite


def _m(success: bool, collisions: int = 0) -> dict:
    return {"success": success, "collisions": collisions, "converged": success or collisions > 0,
            "t_converge_s": 2.0 if success else None, "min_clearance_mm": -3.0 if collisions else 20.0}


def test_outcome_is_success_stall_or_collision():
    assert outcome(_m(True)) == 0
    assert outcome(_m(False)) == 1                 # no collision, not converged
    assert outcome(_m(False, collisions=2)) == 2   # converged or not: a collision is a collision


def test_matrix_orders_scenes_from_most_methods_succeeding():
    scenes = [{"index": 0, "methods": {"a": _m(False, 1), "b": _m(False, 1)}},
              {"index": 1, "methods": {"a": _m(True), "b": _m(True)}},
              {"index": 2, "methods": {"a": _m(True), "b": _m(False)}},
              {"index": 3, "methods": {"a": _m(False), "b": _m(False)}}]
    mat, order = outcome_matrix(scenes, ["a", "b"])
    assert order == [1, 2, 3, 0]        # both succeed, one, none with stalls, none with collisions
    assert mat.tolist() == [[0, 0, 1, 2], [0, 1, 1, 2]]
    assert mat.shape == (2, 4) and np.issubdtype(mat.dtype, np.integer)


def test_plot_is_drawn_from_a_comparison_document(tmp_path):
    scenes = [{"index": i, "methods": {"lce": _m(i % 3 != 0, i % 5 == 0), "none": _m(i % 2 == 0)}}
              for i in range(12)]
    doc = {"seed": 0, "duration_s": 10.0, "scenes": scenes,
           "summary": {"lce": {"method": "LCE"}, "none": {"method": "no avoidance"}}}
    plot_suite(doc, tmp_path / "suite.png")
    assert (tmp_path / "suite.png").stat().st_size > 20_000


def _doc(scenes, **extra):
    return {"seed": 0, "duration_s": 10.0, "scenes": scenes,
            "summary": {"a": {"method": "A"}, "b": {"method": "B"}}, **extra}


def test_matrix_rows_keep_the_method_order_when_no_scene_fails():
    import matplotlib.pyplot as plt

    from lce_ctrl.compare.suite_plots import suite_figure

    fig = suite_figure(_doc([{"index": 0, "methods": {"a": _m(True), "b": _m(True)}}]))
    a_out, a_mat = fig.axes[0], fig.axes[3]
    top_first = lambda ax: [t.get_text() for t in sorted(ax.get_yticklabels(),  # noqa: E731
                                                          key=lambda t: -ax.transData.transform((0, t.get_position()[1]))[1])]
    fig.canvas.draw()
    assert top_first(a_mat) == top_first(a_out) == ["A", "B"]
    assert "1 scene " in fig._suptitle.get_text() and "0 scenes where" in a_mat.get_title()
    plt.close(fig)


def test_one_scene_draws_visible_curves_and_an_aborted_suite_says_so():
    import matplotlib.pyplot as plt

    from lce_ctrl.compare.suite_plots import suite_figure

    fig = suite_figure(_doc([{"index": 0, "methods": {"a": _m(True), "b": _m(False)}}],
                            aborted="interrupted after 1 of 200 scenes"))
    a_clr, a_t = fig.axes[1], fig.axes[2]
    for ax in (a_clr, a_t):
        curves = [line for line in ax.get_lines() if line.get_label() in ("A", "B")]
        assert curves, (ax.get_title(), [line.get_label() for line in ax.get_lines()])  # never an empty check
        for line in curves:
            assert len(set(map(tuple, line.get_xydata().tolist()))) >= 2, (ax.get_title(), line.get_label())
    assert "incomplete: interrupted after 1 of 200 scenes" in fig._suptitle.get_text()
    plt.close(fig)


def test_the_clearance_panel_shows_the_deepest_contact_and_tells_the_methods_apart():
    """The panel was cut at -20 mm (APF's -21.6 mm fell off, so LCE looked like the deepest) and had no legend,
    with six solid lines over each other."""
    import matplotlib.pyplot as plt

    from lce_ctrl.compare.suite_plots import suite_figure

    deep = dict(_m(False, collisions=3), min_clearance_mm=-31.5)
    fig = suite_figure(_doc([{"index": 0, "methods": {"a": _m(True), "b": deep}},
                             {"index": 1, "methods": {"a": _m(False, collisions=1), "b": _m(True)}}]))
    a_clr = fig.axes[1]
    assert a_clr.get_xlim()[0] <= -31.5
    assert [t.get_text() for t in a_clr.get_legend().get_texts()] == ["A", "B"]
    a, b = (line for line in a_clr.get_lines() if line.get_label() in ("A", "B"))
    assert a.get_linestyle() != b.get_linestyle()
    plt.close(fig)
