"""Plots of a study (matplotlib, Agg), drawn from its table only (kg; axis values as given).

- ``curve`` (one numeric axis): verified capacity and open-loop bound against the parameter;
  infeasible points (no payload at all) as red crosses on the axis, points whose controller did
  not verify as hollow circles at their bound, pending points as grey ticks; each ended point's
  bound marked by its main binding limit (the first of its ``binding``, the one active longest;
  one marker and legend entry per limit, e.g. ``torque upper limit joint 2``). A load diagram
  (an axis ``payload.com.N``) is this curve against the centre-of-mass offset.
- ``map`` (a goal grid: axes ``trajectory.goal.0`` and ``trajectory.goal.1`` of a planar
  point-to-point study): the verified capacity at each goal over the workspace, with the arm
  drawn at its start pose and the start point marked.
- ``grid`` (any other two numeric axes): the verified capacity as a heat map over the two.

A rendering is kept in memory per study and table state (:data:`_CACHE`), so polling pages do
not redraw an unchanged study.
"""

from __future__ import annotations

import io
import json
import textwrap
import threading
from collections import OrderedDict
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.schemas.study import StudyView, axis_label, is_load_diagram
from app.web.plot_data import planar_arm

GOAL_AXES = ("trajectory.goal.0", "trajectory.goal.1")
PENDING = {"queued", "running"}
_CACHE: OrderedDict[str, bytes] = OrderedDict()
_LOCK = threading.Lock()
CACHE_ENTRIES = 32
BINDING_MARKERS = ("s", "^", "D", "v", "P", "X")  # one per distinct limit on the curve; more share "other"
BINDING_COLORS = ("tab:purple", "tab:green", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")


class NoPlot(Exception):
    """The study's axes are not numeric: there is nothing to draw."""


TITLE_WIDTH = 75  # characters per title line that fit the 8-inch figure at the default font size


def _title(view: StudyView, what: str) -> str:
    """A title with the study's name as plain text (a ``$`` would start matplotlib's mathtext), in
    at most two lines that fit the figure: a long name is cut at a word with an ellipsis (the page
    shows it in full), what the plot shows is always kept whole."""
    name = view.name or "study"
    room = 2 * TITLE_WIDTH - len(what) - 2
    if len(name) > room:
        name = textwrap.shorten(name, width=max(room, 12), placeholder=" …")
    return textwrap.fill(f"{name}: {what}", width=TITLE_WIDTH).replace("$", r"\$")


def kind(view: StudyView, base: dict[str, Any]) -> str | None:
    """Which plot the study gets: ``curve``, ``map``, ``grid`` or None (non-numeric axes)."""
    paths = tuple(a.path for a in view.axes)
    numeric = all(isinstance(p.values.get(path), int | float) and not isinstance(p.values.get(path), bool)
                  for p in view.points for path in paths)  # fmt: skip
    if not numeric:
        return None
    if len(paths) == 1:
        return "curve"
    if paths == GOAL_AXES and (base.get("trajectory") or {}).get("type") == "point-to-point":
        return "map"
    return "grid"


def render(view: StudyView, base: dict[str, Any]) -> bytes:
    """The study's plot as PNG. Raises :class:`NoPlot` when the study has none (:func:`kind`)."""
    which = kind(view, base)
    if which is None:
        raise NoPlot("this study's axes are not numeric: no plot")
    state = json.dumps([view.id, [(p.status, p.dlcc_kg, p.open_loop_dlcc_kg, p.binding) for p in view.points]])
    with _LOCK:
        if state in _CACHE:
            _CACHE.move_to_end(state)
            return _CACHE[state]
        fig = Figure(figsize=(8.0, 5.6 if which == "map" else 4.8), dpi=100)
        FigureCanvasAgg(fig)
        {"curve": _curve, "map": _map, "grid": _grid}[which](fig, view, base)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        png = buf.getvalue()
        _CACHE[state] = png
        while len(_CACHE) > CACHE_ENTRIES:
            _CACHE.popitem(last=False)
    return png


def _figures(view: StudyView, paths: tuple[str, ...]) -> dict[str, np.ndarray]:
    pts = view.points
    out = {f"x{i}": np.array([float(p.values[path]) for p in pts]) for i, path in enumerate(paths)}
    out["cap"] = np.array([np.nan if p.dlcc_kg is None else p.dlcc_kg for p in pts])
    out["bound"] = np.array([np.nan if p.open_loop_dlcc_kg is None else p.open_loop_dlcc_kg for p in pts])
    status = np.array([p.status.value for p in pts])
    out["pending"] = np.isin(status, list(PENDING))
    out["infeasible"] = ~out["pending"] & ((status == "infeasible") | ~(out["bound"] > 0))
    out["unverified"] = ~out["pending"] & ~out["infeasible"] & np.isnan(out["cap"])
    out["binding"] = np.array([p.binding[0] if p.binding else "" for p in pts], dtype=object)  # the main limit
    return out


def _what(view: StudyView, paths: tuple[str, ...]) -> str:
    """The title's words: ``load diagram, capacity`` for centre-of-mass axes (unless the study's
    name says so already), else ``capacity``."""
    named = "load diagram" in view.name.lower()
    return "load diagram, capacity" if is_load_diagram(paths) and not named else "capacity"


def _mark_binding(ax: Any, x: np.ndarray, f: dict[str, np.ndarray]) -> None:
    """Each ended, feasible point's bound marked by its main binding limit, one marker and legend
    entry per limit (beyond :data:`BINDING_MARKERS` limits, the rest share one ``other limits``)."""
    feasible = ~f["pending"] & ~f["infeasible"] & np.isfinite(f["bound"]) & (f["binding"] != "")
    labels = list(dict.fromkeys(f["binding"][feasible]))
    keep = len(BINDING_MARKERS) - 1 if len(labels) > len(BINDING_MARKERS) else len(labels)
    groups = [(label, {label}) for label in labels[:keep]]
    if labels[keep:]:
        groups.append(("other limits", set(labels[keep:])))
    for (label, members), marker, color in zip(groups, BINDING_MARKERS, BINDING_COLORS, strict=False):
        at = feasible & np.array([b in members for b in f["binding"]], dtype=bool)
        ax.plot(x[at], f["bound"][at], marker, mfc="none", color=color, ms=9, mew=1.5, label=f"binds: {label}")


def _curve(fig: Figure, view: StudyView, _base: dict[str, Any]) -> None:
    path = view.axes[0].path
    f = _figures(view, (path,))
    x = f["x0"]
    order = np.argsort(x)
    ax = fig.subplots()
    for key, style, color, label in (("bound", "--.", "tab:gray", "open-loop bound"),
                                     ("cap", "-o", "tab:blue", "verified capacity (DLCC)")):  # fmt: skip
        known = order[np.isfinite(f[key][order])]  # a line through the points that have the figure
        ax.plot(x[known], f[key][known], style, color=color, ms=4, label=label)
    if f["unverified"].any():
        ax.plot(x[f["unverified"]], f["bound"][f["unverified"]], "o", mfc="none", color="tab:orange",
                label="controller not verified")  # fmt: skip
    if f["infeasible"].any():
        ax.plot(x[f["infeasible"]], np.zeros(int(f["infeasible"].sum())), "x", color="tab:red", ms=8,
                mew=2, label="infeasible")  # fmt: skip
    if f["pending"].any():
        ax.plot(x[f["pending"]], np.zeros(int(f["pending"].sum())), "|", color="0.6", ms=10, label="pending")
    _mark_binding(ax, x, f)
    label = axis_label(path)
    ax.set_xlabel(label)
    ax.set_ylabel("payload (kg)")
    ax.set_title(_title(view, f"{_what(view, (path,))} vs {label.removesuffix(' (m)')}"))
    ax.set_ylim(bottom=-0.05 * max(1.0, float(np.nanmax(np.append(f["bound"], 0.0)))))
    ax.legend(loc="best")


def _map(fig: Figure, view: StudyView, base: dict[str, Any]) -> None:
    f = _figures(view, GOAL_AXES)
    ax = fig.subplots()
    done = ~f["pending"] & ~np.isnan(f["cap"])
    sc = ax.scatter(f["x0"][done], f["x1"][done], c=f["cap"][done], cmap="viridis", s=160, marker="s",
                    vmin=0.0, edgecolors="none")  # fmt: skip
    fig.colorbar(sc, ax=ax, label="verified capacity (kg)")
    if f["unverified"].any():
        ax.scatter(f["x0"][f["unverified"]], f["x1"][f["unverified"]], s=60, facecolors="none",
                   edgecolors="tab:orange", label="controller not verified")  # fmt: skip
    if f["infeasible"].any():
        ax.scatter(f["x0"][f["infeasible"]], f["x1"][f["infeasible"]], marker="x", color="tab:red", s=50,
                   label="infeasible")  # fmt: skip
    if f["pending"].any():
        ax.scatter(f["x0"][f["pending"]], f["x1"][f["pending"]], s=12, color="0.7", label="pending")
    _draw_arm(ax, base)
    ax.set_aspect("equal")
    ax.set_xlabel("goal x (m)")
    ax.set_ylabel("goal y (m)")
    ax.set_title(_title(view, "capacity over the workspace"))
    ax.legend(loc="upper left", fontsize=8)


def _draw_arm(ax: Any, base: dict[str, Any]) -> None:
    """The arm at its start pose (2R planar arms; others are not drawn) and its reach."""
    traj = base.get("trajectory") or {}
    arm = planar_arm({"spec": base})
    if arm is None or arm.dof != 2 or "start" not in traj:
        return
    from app.solver.problem.trajectories import ik_2r

    q = ik_2r(arm, tuple(traj["start"]), traj.get("elbow", "positive"), "trajectory.start")
    pts = arm.link_points(q)
    ax.plot(pts[:, 0], pts[:, 1], "-o", color="black", lw=3, ms=5, label="arm at the start")
    ax.plot(*traj["start"], "*", color="tab:red", ms=14, label="start")
    reach = arm.reach
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(reach * np.cos(t), reach * np.sin(t), ":", color="0.5", lw=1)


def _grid(fig: Figure, view: StudyView, _base: dict[str, Any]) -> None:
    paths = tuple(a.path for a in view.axes)
    f = _figures(view, paths)
    xs, ys = np.unique(f["x0"]), np.unique(f["x1"])
    grid = np.full((len(ys), len(xs)), np.nan)
    for x, y, c in zip(f["x0"], f["x1"], f["cap"], strict=True):
        grid[np.searchsorted(ys, y), np.searchsorted(xs, x)] = c
    ax = fig.subplots()
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis", vmin=0.0)
    fig.colorbar(mesh, ax=ax, label="verified capacity (kg)")
    if f["infeasible"].any():
        ax.scatter(f["x0"][f["infeasible"]], f["x1"][f["infeasible"]], marker="x", color="tab:red", label="infeasible")
        ax.legend(loc="best")
    ax.set_xlabel(axis_label(paths[0]))
    ax.set_ylabel(axis_label(paths[1]))
    ax.set_title(_title(view, f"{_what(view, paths)} over {paths[0]} x {paths[1]}"))
