"""Shared test data: the tests make their own clouds (boxes' surfaces, sampled)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

WORKSPACE = Path(__file__).resolve().parents[3]


def need(condition: bool, reason: str) -> None:
    """Skips with the reason, or fails under CI=true (where everything must be there)."""
    if condition:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason} (CI=true: the test must run)")
    pytest.skip(reason)


def box_surface(size, centre, n, rng):
    """n points on the surface of an axis-aligned box, area-weighted."""
    sx, sy, sz = size
    faces = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    which = rng.choice(6, size=n, p=faces / faces.sum())
    p = (rng.random((n, 3)) - 0.5) * np.array(size)
    axis = which // 2
    sign = np.where(which % 2 == 0, -0.5, 0.5)
    p[np.arange(n), axis] = sign * np.array(size)[axis]
    return p + np.array(centre)


def chair(n: int, seed: int) -> np.ndarray:
    """An asymmetric chair-like shape about a unit across: seat, back, two legs."""
    rng = np.random.default_rng(seed)
    parts = [
        ((0.5, 0.5, 0.08), (0.0, 0.0, 0.0), 0.35),
        ((0.5, 0.08, 0.6), (0.0, 0.21, 0.3), 0.35),
        ((0.06, 0.06, 0.45), (0.2, -0.2, -0.25), 0.15),
        ((0.06, 0.06, 0.45), (-0.2, -0.2, -0.25), 0.15),
    ]
    counts = rng.multinomial(n, [w for *_, w in parts])
    return np.concatenate(
        [box_surface(s, c, k, rng) for (s, c, _), k in zip(parts, counts)]
    ).astype(np.float32)


def rigid(axis, degrees: float, t) -> np.ndarray:
    """The 4×4 rotation by `degrees` about `axis` (Rodrigues), then translation `t`."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = np.radians(degrees)
    r = np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k
    g = np.eye(4)
    g[:3, :3], g[:3, 3] = r, t
    return g


def apply(g: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (points @ g[:3, :3].T + g[:3, 3]).astype(np.float32)


def pose_error(a: np.ndarray, b: np.ndarray):
    """(rotation in degrees, translation) between two 4×4 transforms."""
    d = np.linalg.inv(a) @ b
    c = np.clip((np.trace(d[:3, :3]) - 1) / 2, -1.0, 1.0)
    return float(np.degrees(np.arccos(c))), float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def save_xyz(path: Path, points: np.ndarray) -> Path:
    np.savetxt(path, points, fmt="%.9g")
    return path


@pytest.fixture(scope="session")
def pnlk_bin() -> str:
    """The `pnlk` command line of this workspace (PNLK_BIN, or the newest target/ build)."""
    if os.environ.get("PNLK_BIN"):
        return os.environ["PNLK_BIN"]
    built = [WORKSPACE / "target" / p / "pnlk" for p in ("debug", "release")]
    built = [p for p in built if p.exists()]
    if built:
        return str(max(built, key=lambda p: p.stat().st_mtime))
    found = shutil.which("pnlk")
    need(found is not None, "no pnlk binary: run cargo build first (or set PNLK_BIN)")
    return found


@pytest.fixture
def pair():
    """A template, and an independent sample of it moved by a known pose (the truth maps the
    source onto the template)."""
    template = chair(1500, 1)
    truth = rigid([0.3, -0.5, 0.8], 25.0, [0.05, -0.03, 0.04])
    source = apply(np.linalg.inv(truth), chair(1500, 2))
    return source, template, truth
