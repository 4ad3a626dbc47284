"""Helpers of the tests that take pinocchio as the oracle of our dynamics."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pinocchio as pin


def pin_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Our joint angles (rad) as pinocchio's configuration: continuous joints take (cos, sin)."""
    out = []
    for j, qi in zip(list(model.joints)[1:], q, strict=True):
        out += [np.cos(qi), np.sin(qi)] if j.nq == 2 else [qi]
    return np.array(out)


def flat(a: object) -> np.ndarray:
    """A CasADi DM (or array) as a flat float array, converted first: numpy functions applied to a
    DM itself are deprecated in CasADi 3.8."""
    return np.asarray(a, dtype=float).ravel()


def rel(a: object, b: np.ndarray) -> float:
    """Largest absolute difference relative to the largest entry of the oracle's ``b``."""
    return float(np.abs(np.asarray(a, dtype=float) - b).max() / max(np.abs(b).max(), 1e-12))
