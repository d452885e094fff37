"""The experiment's figures, drawn like the paper's Fig. 4 and Fig. 5 (matplotlib)."""

import io
import math
import os
from collections.abc import Mapping
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402

from executor.world.scenario import Scenario  # noqa: E402
from executor.world.tasks import ShelfPose, shelf_polygon  # noqa: E402
from learning.concepts import Concept, ConceptLibrary  # noqa: E402
from learning.demonstration import analyse_demonstrations  # noqa: E402
from perception.files import write_bytes_atomic  # noqa: E402
from perception.state import Dataset  # noqa: E402

TEACHER_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")


def _save(fig: plt.Figure, path: str | os.PathLike) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())


def learning_curve_figure(results: Mapping[str, Any], path: str | os.PathLike, *, teachers: int = 3) -> None:
    """Fig. 5: coverage of all data against n, combined and for individual teachers."""
    curve = results["learning_curve"]
    per_teacher = curve["per_teacher"]
    chosen = sorted(per_teacher, key=lambda t: -len(per_teacher[t]["n"]))[:teachers]
    panels = [("all teachers (combined)", curve)] + [(f"teacher {t}", per_teacher[t]) for t in chosen]
    cols = 2
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(9, 3.4 * rows), squeeze=False)
    for ax, (title, data) in zip(axes.flat, panels):
        n = data["n"]
        ax.plot(n, data["continuous"], "r--", marker=".", label="continuous models only")
        ax.plot(n, data["grounded"], "b-", marker=".", label="with grounded concepts")
        if "grounded_paper" in data:
            ax.plot(n, data["grounded_paper"], "g:", marker=".", label="with grounded concepts, the paper's rule")
        ax.set_title(f"{curve['task']}: {title}")
        ax.set_xlabel("number of demonstrations n")
        ax.set_ylabel("coverage of all the data")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    axes.flat[0].legend(loc="lower right")
    orderings = results.get("protocol", {}).get("orderings", "")
    fig.suptitle(f"Learning curves of {curve['task']} (averaged over {orderings} random orderings)")
    fig.tight_layout()
    _save(fig, path)


def _box(model, scale: float = 1.0) -> np.ndarray:
    """Corners (4, 2) of a 2-D model's region: mu +- tau along its components."""
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * model.tau_ * scale
    return model.mean_ + corners @ model.components_


def _top_view(points: np.ndarray) -> np.ndarray:
    """W's (x, y) drawn as a person behind the robot sees the table: right is -y, up is x."""
    return np.column_stack([-points[:, 1], points[:, 0]])


def _values(dataset: Dataset, concept: Concept) -> tuple[np.ndarray, list[str]]:
    analyses = [a for a in analyse_demonstrations(dataset.demonstrations, dataset.percepts) if a.accepted]
    if concept.role == "criterion":
        values = [a.start_belief.values[concept.base_percept] for a in analyses]
    else:
        analyses = [a for a in analyses if concept.base_percept in a.changed]
        values = [a.end_belief.values[concept.base_percept] for a in analyses]
    return np.array(values).reshape(len(values), -1), [a.teacher for a in analyses]


def concept_figure(
    library: ConceptLibrary, datasets: Mapping[str, Dataset], scenario: Scenario, path: str | os.PathLike
) -> None:
    """Fig. 4: (a) location concepts over the table and shelf outlines with the
    demonstrations coloured by teacher; (b) width, height and corners; (c) hue. Concepts
    of the tasks in `datasets` are drawn."""
    concepts = [c for c in library if c.task in datasets]
    locations = [c for c in concepts if c.base_percept in ("location", "shelf_location")]
    shapes = [c for c in concepts if c.base_percept in ("width", "height", "corners")]
    hues = [c for c in concepts if c.base_percept == "hue"]
    teachers = sorted({d.teacher for ds in datasets.values() for d in ds.demonstrations})
    colour_of = {t: TEACHER_COLOURS[i % len(TEACHER_COLOURS)] for i, t in enumerate(teachers)}
    ncols = 4
    location_rows = max(1, math.ceil(len(locations) / ncols))
    fig = plt.figure(figsize=(4.2 * ncols, 3.6 * (location_rows + 2)))
    grid = fig.add_gridspec(location_rows + 2, ncols)

    table_lo = np.asarray(scenario.table.center_xy) - 0.5 * np.asarray(scenario.table.size)
    table_hi = table_lo + np.asarray(scenario.table.size)
    for k, c in enumerate(locations):
        ax = fig.add_subplot(grid[k // ncols, k % ncols])
        values, who = _values(datasets[c.task], c)
        if c.base_percept == "location":
            corners = _top_view(np.array([table_lo, [table_lo[0], table_hi[1]], table_hi, [table_hi[0], table_lo[1]]]))
            ax.add_patch(Polygon(corners, fill=False, edgecolor="dimgrey", lw=2, label="table top"))
            shelf = _top_view(shelf_polygon(scenario, ShelfPose.default(scenario)))
            ax.add_patch(Polygon(shelf, fill=False, edgecolor="dimgrey", lw=1, ls=":", label="shelf (a typical pose)"))
            ax.set_xlabel("-y (m), the robot's right ->")
            ax.set_ylabel("x (m), away from the robot")
        else:
            w, d = scenario.shelf.size[1], scenario.shelf.size[0]
            ax.add_patch(Rectangle((-w / 2, -d / 2), w, d, fill=False, edgecolor="dimgrey", lw=2, label="shelf top"))
            ax.set_xlabel("-y in the shelf's frame (m)")
            ax.set_ylabel("x in the shelf's frame (m)")
        ax.add_patch(Polygon(_top_view(_box(c.model)), color="0.55", alpha=0.45, label="concept region"))
        points = _top_view(values)
        for t in teachers:
            mask = np.array([w == t for w in who], dtype=bool)
            if mask.any():
                ax.scatter(points[mask, 0], points[mask, 1], s=16, marker="s", color=colour_of[t], label=t)
        ax.set_title(f"(a) {c.id} {c.name!r}\n{c.task} {c.role}, {c.base_percept}", fontsize=10)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.margins(0.08)
        if k == 0:
            handles, labels = ax.get_legend_handles_labels()
    row = location_rows
    for k, percept in enumerate(("width", "height", "corners")):
        ax = fig.add_subplot(grid[row, k])
        members = [c for c in shapes if c.base_percept == percept]
        for i, c in enumerate(members):
            mu, tau = float(c.model.mean_[0]), float(c.model.tau_[0])
            ax.barh(i, 2 * tau, left=mu - tau, color="0.8", edgecolor="0.4", height=0.6)
            values, _ = _values(datasets[c.task], c)
            ax.scatter(values[:, 0], np.full(len(values), i), s=10, color="k", zorder=3)
        ax.set_yticks(range(len(members)), [f"{c.id} {c.name}" for c in members], fontsize=8)
        ax.set_xlabel(percept + (" (vertices)" if percept == "corners" else " (m)"))
        ax.set_title(f"(b) {percept}: concept extent (grey), demonstrations (dots)", fontsize=10)
    for k, c in enumerate(hues[:ncols]):
        ax = fig.add_subplot(grid[row + 1, k])
        bins = np.arange(c.model.n_features_in_)
        colours = [matplotlib.colors.hsv_to_rgb(((b + 0.5) / len(bins), 0.8, 0.85)) for b in bins]
        values, _ = _values(datasets[c.task], c)
        for v in values:
            ax.plot(bins, v, color="0.6", lw=0.5, alpha=0.6)
        ax.bar(bins, c.model.mean_, color=colours, edgecolor="0.3", alpha=0.9)
        ax.set_xlabel("hue bin (16 over the colour circle)")
        ax.set_ylabel("share of the blob's pixels")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"(c) {c.id} {c.name!r}: prototype (bars), demonstrations (lines)", fontsize=10)
    fig.suptitle("Concepts grounded from " + " and ".join(sorted(datasets)), fontsize=13)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    if locations:
        fig.legend(handles, labels, loc="upper right", ncol=len(labels), fontsize=8, frameon=False)
    _save(fig, path)


def teach_execute_figure(results: Mapping[str, Any], path: str | os.PathLike) -> None:
    """The teach-then-execute curve: completion of the whole task in new scenes against the
    number of demonstrations, with grounded concepts and with continuous models only, a
    panel per task; the bars are each mean's spread (min to max) over the orderings."""
    tasks = results["tasks"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.6), squeeze=False)
    protocol = results["protocol"]
    for ax, (task, row) in zip(axes.flat, tasks.items()):
        n = np.asarray(row["n"], dtype=float)
        for mode, style, label in (("continuous", "r--", "continuous models only"),
                                   ("grounded", "b-", "with grounded concepts")):
            figures = row[mode]["completion_true"]
            mean = np.array([np.nan if v is None else v for v in figures["mean"]], dtype=float)
            low = mean - np.array([np.nan if v is None else v for v in figures["min"]], dtype=float)
            high = np.array([np.nan if v is None else v for v in figures["max"]], dtype=float) - mean
            ax.errorbar(n, mean, yerr=[low, high], fmt=style, marker=".", capsize=3, label=label)
        ax.set_xscale("log")
        ax.set_xticks(n)
        ax.set_xticklabels([str(int(v)) for v in n])
        ax.minorticks_off()
        ax.set_title(f"{task} ({row['demonstrations']} demonstrations)")
        ax.set_xlabel("demonstrations learned from n")
        ax.set_ylabel("completion of the true task")
        ax.set_ylim(-0.02, 1.05)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(loc="lower right")
    scenes = protocol["scenes"]
    fig.suptitle(f"Teach, then execute in {scenes} new scene{'' if scenes == 1 else 's'} "
                 f"(mean over {protocol['orderings']} orderings; bars: min to max)")
    fig.tight_layout()
    _save(fig, path)


def generalisation_figure(document: Mapping[str, Any], path: str | os.PathLike) -> None:
    """The held-out score against n, a panel per task: grounded (solid) and continuous
    (dashed), a colour per teacher set, each point with its standard error over the
    orderings."""
    tasks = document["tasks"]
    cols = min(4, len(tasks))
    rows = math.ceil(len(tasks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    sets = list(next(iter(tasks.values())))
    for ax, (task, by_set) in zip(axes.flat, tasks.items()):
        for k, name in enumerate(sets):
            row = by_set.get(name)
            if not row or not row["n"]:
                continue
            colour = TEACHER_COLOURS[k % len(TEACHER_COLOURS)]
            sem = row.get("sem", {})
            ax.errorbar(row["n"], row["grounded"], yerr=sem.get("grounded"), fmt="-", color=colour, marker=".",
                        capsize=2, label=f"{name}: grounded")
            ax.errorbar(row["n"], row["continuous"], yerr=sem.get("continuous"), fmt="--", color=colour, marker=".",
                        capsize=2, label=f"{name}: continuous")
        ax.set_title(task)
        ax.set_xscale("log")
        ax.set_xlabel("demonstrations n")
        ax.set_ylabel("held-out score")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(tasks):]:
        ax.axis("off")
    axes.flat[0].legend(loc="lower right", fontsize=7)
    fig.suptitle(f"Held-out score against n (mean and standard error over {document['protocol']['orderings']} orderings)")
    fig.tight_layout()
    _save(fig, path)
