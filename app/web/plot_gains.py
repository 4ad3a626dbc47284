"""Plots of the gain table: the time-varying Galerkin coefficients c_j(t), grouped by monomial
type (position x position, position x velocity, velocity x velocity); for many joints, per joint
the 2-norm of the coefficients that shape its feedback."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from app.web.plot_data import PlotUnavailable
from app.web.plot_layout import MAX_COLUMNS


def draw_coefficients(fig: Figure, result: dict[str, Any]) -> None:
    g = result.get("gains")
    if not g or not g.get("coefficients"):
        raise PlotUnavailable("this job has no gain table")
    t = np.asarray(g["time"], dtype=float)
    c = np.asarray(g["coefficients"], dtype=float)
    basis = [tuple(e) for e in g["basis"]]
    names = g.get("basis_names") or [f"phi{j + 1}" for j in range(len(basis))]
    reach = g.get("reaches_torque") or [True] * len(basis)
    n = int(g.get("dof") or len(basis[0]) // 2)
    groups: dict[int, list[int]] = {0: [], 1: [], 2: []}
    for j, e in enumerate(basis):
        groups[min(2, sum(p for i, p in enumerate(e) if i >= n))].append(j)
    labels = {0: "position × position", 1: "position × velocity", 2: "velocity × velocity"}
    sym = "z" if g.get("coordinates") == "error" else "x"
    if n > MAX_COLUMNS:
        _draw_coefficient_norms(fig, g, t, c, basis, reach, n, groups, sym)
        return
    used = [k for k in (0, 1, 2) if groups[k]]
    axes = fig.subplots(1, len(used), squeeze=False)[0]
    for ax, k in zip(axes, used, strict=True):
        for j in groups[k]:
            if reach[j]:
                ax.plot(t, c[:, j], lw=2, label=f"c{j + 1}: {names[j]}")
            else:
                ax.plot(t, c[:, j], ":", color="0.55", lw=2, label=f"c{j + 1}: {names[j]} (unused)")
        unused = not any(reach[j] for j in groups[k])
        ax.set_title(labels[k] + ("\nunused: never reach the torque" if unused else ""))
        ax.set_xlabel("time (s)")
        ax.set_ylabel("coefficient c_j(t)")
        ax.legend(loc="best", fontsize=9)
    fig.suptitle(
        f"Galerkin coefficients over {sym} ({g.get('coordinates', 'state')} coordinates, {g.get('controller', '')});"
        " dotted grey = monomials without a velocity (g(x)^T removes them)",
        fontsize=11,
    )


def _draw_coefficient_norms(
    fig: Figure,
    g: dict[str, Any],
    t: np.ndarray,
    c: np.ndarray,
    basis: list[tuple[int, ...]],
    reach: list[bool],
    n: int,
    groups: dict[int, list[int]],
    sym: str,
) -> None:
    """Many joints: one line per joint, the 2-norm over the used monomials of a group that
    contain that joint's velocity (the coefficients that shape joint j's feedback)."""
    labels = {1: "position × velocity", 2: "velocity × velocity"}
    used = [k for k in (1, 2) if any(reach[j] for j in groups[k])]
    if not used:
        raise PlotUnavailable("no coefficient reaches the torque")
    axes = fig.subplots(1, len(used), squeeze=False)[0]
    for ax, k in zip(axes, used, strict=True):
        for joint in range(n):
            cols = [j for j in groups[k] if reach[j] and basis[j][n + joint] > 0]
            if cols:
                ax.plot(t, np.linalg.norm(c[:, cols], axis=1), lw=2, color=f"C{joint}", label=f"joint {joint + 1}")
        if all(line.get_ydata().min() > 0 for line in ax.get_lines()):
            ax.set_yscale("log")
        ax.set_title(f"{labels[k]} monomials")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("‖c‖₂ over that joint's monomials")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right center")
    n_used, n_pos = sum(bool(r) for r in reach), len(groups[0])
    fig.suptitle(
        f"Galerkin coefficients over {sym} ({g.get('coordinates', 'state')} coordinates), per joint: {n_used} of "
        f"{len(basis)} monomials reach the torque; the {n_pos} position × position ones never do",
        fontsize=11,
    )
