"""``suite.png`` of the randomized suite: what the table's rates are made of, per method and per scene.

Four panels, each answering a question the table cannot: how each method's scenes split into
success, stall and collision; how close the arm came (the distribution of each scene's minimum
clearance, contacts left of 0); how soon the scenes converged (the share of all scenes converged
by time t, whose plateau is the success rate); and which scenes fail for which method (a scene
that fails for every method is a limit of the scene, not of one method).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from ..sim.summary import count_text  # noqa: E402
from .plots import style  # noqa: E402

#: outcome of one method on one scene: its code in the scene matrix, label and colour
OUTCOMES = (("success", "#2ca02c"), ("stall", "#ff9f1c"), ("collision", "#d62728"))


def outcome(m: dict[str, Any]) -> int:
    """0 success (converged, no collision), 1 stall (no collision, not converged), 2 collision."""
    if m["collisions"] > 0:
        return 2
    return 0 if m["success"] else 1


def outcome_matrix(scenes: Sequence[dict[str, Any]], keys: Sequence[str]) -> tuple[np.ndarray, list[int]]:
    """Outcomes, methods x scenes, with the scenes ordered from the most methods succeeding to the
    fewest (then by index); and the scene indices in that order."""
    m = np.array([[outcome(s["methods"][k]) for s in scenes] for k in keys], dtype=int).reshape(len(keys), -1)
    order = sorted(range(len(scenes)), key=lambda i: (-int(np.sum(m[:, i] == 0)), int(np.sum(m[:, i] == 2)),
                                                      scenes[i]["index"]))
    return m[:, order], [scenes[i]["index"] for i in order]


def _ecdf(values: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    v = np.sort(np.asarray(values, dtype=float))
    return v, np.arange(1, len(v) + 1) / max(len(v), 1)


def plot_suite(doc: dict[str, Any], path: Path) -> None:
    """Draw the suite's four panels into ``path`` from a ``comparison.json`` document."""
    fig = suite_figure(doc)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def suite_figure(doc: dict[str, Any]) -> "plt.Figure":
    """The figure :func:`plot_suite` saves (open: the caller closes it)."""
    scenes = doc["scenes"]
    keys = list(doc["summary"])
    labels = [doc["summary"][k]["method"] for k in keys]
    n = len(scenes)
    fig = plt.figure(figsize=(12, 8.5))
    grid = fig.add_gridspec(2, 3, height_ratios=(1.5, 1), hspace=0.45, wspace=0.3)
    a_out, a_clr, a_t = (fig.add_subplot(grid[0, i]) for i in range(3))
    a_mat = fig.add_subplot(grid[1, :])

    mat, order = outcome_matrix(scenes, keys)
    y = np.arange(len(keys))[::-1]
    left = np.zeros(len(keys))
    for code, (name, colour) in enumerate(OUTCOMES):
        share = 100.0 * np.sum(mat == code, axis=1) / max(n, 1)
        a_out.barh(y, share, left=left, color=colour, label=name)
        for yi, l0, w in zip(y, left, share):
            if w >= 6:
                a_out.text(l0 + w / 2, yi, f"{w:.1f}", ha="center", va="center", fontsize=8, color="white")
        left += share
    a_out.set_yticks(y, labels)
    a_out.set_xlim(0, 100)
    a_out.set_xlabel("scenes (%)")
    a_out.set_title("outcome per method")
    a_out.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0, 1.08), ncol=3, frameon=False)

    deepest = 0.0
    for i, k in enumerate(keys):
        clear = [s["methods"][k]["min_clearance_mm"] for s in scenes
                 if s["methods"][k]["min_clearance_mm"] is not None]
        x, f = _ecdf(clear)
        # each method its own dash pattern (the six curves lie on each other: APF's was hidden under the others)
        look = style(i)
        if len(x):  # from 0 % at the smallest value to 100 % past the panel's right edge (one scene is a line too)
            a_clr.step(np.r_[x[0], x, max(x[-1], 150.0)], 100 * np.r_[0.0, f, 1.0], where="post", **look,
                       label=labels[i])
            deepest = min(deepest, float(x[0]))
        conv = [s["methods"][k]["t_converge_s"] for s in scenes if s["methods"][k]["success"]]
        x, f = _ecdf(conv)
        share = 100 * len(conv) / max(n, 1)
        a_t.step(np.r_[0.0, x, doc["duration_s"]], np.r_[0.0, f * share, share],
                 where="post", **look, label=labels[i])
    a_clr.axvline(0, color="k", lw=1)
    a_clr.text(0, 98, " contact", fontsize=8, va="top")
    # down to the deepest penetration of any method (a fixed -20 mm cut APF's, LRCM's and no avoidance's off)
    a_clr.set_xlim(min(-20.0, 5.0 * np.floor(deepest / 5.0) - 5.0), 150)
    a_clr.legend(fontsize=7, loc="lower right")
    a_clr.set_ylim(0, 100)
    a_clr.set_xlabel("minimum clearance in the scene (mm)")
    a_clr.set_ylabel("scenes at or below (%)")
    a_clr.set_title("how close the arm came")
    a_t.set_xlim(0, doc["duration_s"])
    a_t.set_ylim(0, 100)
    a_t.set_xlabel("time (s)")
    a_t.set_ylabel("scenes converged, no collision (%)")
    a_t.set_title("how soon (plateau = success rate)")
    a_t.legend(fontsize=8, loc="lower right")
    for a in (a_out, a_clr, a_t):
        a.grid(alpha=0.3)

    failing = [j for j in range(n) if np.any(mat[:, j] != 0)]
    everyone = int(np.sum(np.all(mat != 0, axis=0))) if n else 0
    if failing:
        a_mat.imshow(mat[:, failing], aspect="auto", interpolation="nearest",
                     cmap=ListedColormap([c for _, c in OUTCOMES]), vmin=0, vmax=len(OUTCOMES) - 1)
        a_mat.set_xticks(range(len(failing)), [str(order[j]) for j in failing], rotation=90,
                         fontsize=7 if len(failing) <= 60 else 5)
    else:  # the same rows as the image would have (first method on top), and no meaningless x axis
        a_mat.set_ylim(len(keys) - 0.5, -0.5)
        a_mat.set_xticks([])
        a_mat.text(0.5, 0.5, "every method succeeds in every scene", transform=a_mat.transAxes,
                   ha="center", va="center")
    a_mat.set_yticks(range(len(keys)), labels)
    a_mat.set_xlabel("scene index, from the most methods succeeding to the fewest")
    a_mat.set_title(f"the {count_text(len(failing), 'scene')} where some method fails ({n - len(failing)} "
                    f"other{'' if n - len(failing) == 1 else 's'}: every method succeeds; {everyone} fail for "
                    "every method)")
    title = f"Randomized suite: {count_text(n, 'scene')} from seed {doc['seed']}, {doc['duration_s']:.0f} s each"
    if doc.get("aborted"):  # the table says so at its top; the picture, shown alone, must say it too
        title += f" (incomplete: {doc['aborted']})"
    fig.suptitle(title)
    return fig
