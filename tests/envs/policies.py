"""Outside controllers for the policy-arm tests: plain functions of the observation."""

from __future__ import annotations

import numpy as np


def gap_follower(obs: dict) -> tuple[float, float]:
    """Steer toward the deepest opening ahead (a reactive F1TENTH lab classic)."""
    scan = obs["scan"]
    angles = np.linspace(-0.75 * np.pi, 0.75 * np.pi, len(scan))
    depth = np.where(np.abs(angles) < 0.5 * np.pi, scan, 0.0)
    depth = np.convolve(depth, np.ones(41) / 41, mode="same")  # wide enough for the car
    best = int(np.argmax(depth))
    return float(np.clip(0.8 * angles[best], -0.4, 0.4)), 1.0


def straight_ahead(obs: dict) -> tuple[float, float]:
    return 0.0, 1.0


def not_an_action(obs: dict) -> str:
    return "fast please"
