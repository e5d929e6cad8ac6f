"""Shared fixtures: the project's datasets cut down, and a small mesh with faces and colours."""

from pathlib import Path

import numpy as np
import pytest

# The repository root's ../shared/datasets (see shared/datasets/README.md).
DATASETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
NAMES = ["fem_bunny", "rigid_pile", "sph_dragon"]


def load_dataset(name: str, frames: int = 20, node_step: int = 8) -> np.ndarray:
    """The first `frames` frames of every `node_step`-th node of a shared dataset (a view of a
    memory map: not contiguous, read only)."""
    path = DATASETS / name / "positions.npy"
    if not path.is_file():
        pytest.skip(f"dataset {path} is not present")
    return np.load(path, mmap_mode="r")[:frames, ::node_step]


@pytest.fixture(params=NAMES)
def dataset(request: pytest.FixtureRequest) -> np.ndarray:
    return load_dataset(request.param)


@pytest.fixture
def bunny() -> np.ndarray:
    return np.ascontiguousarray(load_dataset("fem_bunny"))


@pytest.fixture
def mesh() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 12 × 12 grid sheet waving over 8 frames: positions, int64 faces, uint8 colours."""
    n = 12
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    t = np.linspace(0, 1, 8)[:, None, None]
    positions = np.stack([np.broadcast_to(u, (8, n, n)), np.broadcast_to(v, (8, n, n)), 0.1 * np.sin(6 * u + 3 * t)], axis=-1)
    positions = positions.reshape(8, n * n, 3).astype(np.float32)
    i = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + n], 1), np.stack([i + 1, i + n + 1, i + n], 1)]).astype(np.int64)
    colors = (np.arange(n * n * 3) % 256).astype(np.uint8).reshape(n * n, 3)
    return positions, faces, colors


def max_error(decoded: np.ndarray, original: np.ndarray) -> float:
    """Largest Euclidean distance of a decoded node from the original, in float64."""
    return float(np.linalg.norm(decoded.astype(np.float64) - np.asarray(original, dtype=np.float64), axis=-1).max())


def same_triangles(got: np.ndarray, want: np.ndarray) -> bool:
    """Whether two ``[F, 3]`` arrays hold the same triangles with the same winding, in any order and
    each from any corner: a file gives its faces back reordered and turned (SPEC §7)."""

    def canonical(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.int64)
        turn = np.argmin(t, axis=1)
        rows = np.stack([np.roll(row, -k) for row, k in zip(t, turn)]) if len(t) else t.reshape(0, 3)
        return rows[np.lexsort(rows.T[::-1])]

    return got.shape == want.shape and bool(np.array_equal(canonical(got), canonical(want)))
