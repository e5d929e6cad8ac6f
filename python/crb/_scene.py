"""Scene files in: every format ``crb encode`` reads, as the arrays ``crb.encode`` takes. The
readers are the encoder's own (Rust, with the GIL released), so a file reads here exactly as
the command line reads it."""

from typing import List, NamedTuple, Optional, Union
import os

import numpy as np

from crb import _crb

PathLike = Union[str, "os.PathLike[str]"]


class Scene(NamedTuple):
    """What :func:`read` returns: the arguments ``crb.encode`` takes, as in
    ``crb.encode(s.positions, eps=0.01, faces=s.faces, colors=s.colors, frame_rate=s.frame_rate)``."""

    positions: np.ndarray
    """float32 ``[frames, nodes, 3]`` (float64 files are narrowed, as the encoder narrows them)."""
    faces: Optional[np.ndarray]
    """int32 ``[F, 3]`` triangles (polygons fanned, solids' boundaries), or ``None``."""
    colors: Optional[np.ndarray]
    """uint8 ``[nodes, 3]`` RGB colours, or ``None``."""
    frame_rate: float
    """Frames per second: ``frame_rate=`` when given, else 30 (no format read stores one)."""


class Animation(NamedTuple):
    """One animation of a glTF file, as :func:`animations` lists it."""

    index: int
    """Its index in the file, from 0: what ``animation=`` takes as an ``int``."""
    name: Optional[str]
    """Its name, when the file gives one: what ``animation=`` takes as a ``str``."""
    duration: float
    """Its last key time, seconds."""


def read(
    path: PathLike,
    *,
    animation: Union[str, int, None] = None,
    frame_rate: Optional[float] = None,
    faces: Optional[PathLike] = None,
    colors: Optional[PathLike] = None,
    topology: Optional[PathLike] = None,
) -> Scene:
    """Reads the scene at ``path``: a ``.npy`` (with ``faces.npy`` and ``colors.npy`` beside it),
    ``.pc2`` or ``.mdd`` point cache, a ``.glb`` / ``.gltf`` (skins, morph targets and node
    animation sampled at ``frame_rate``), a ``.pvd`` collection, or a directory, glob pattern
    (``"frames/*.vtu"``) or ``.zip`` of per-frame ``.ply`` / ``.obj`` (directories and globs
    also VTK ``.vtk`` / ``.vtu`` / ``.vtp`` / ``.pvtu``) files in natural order.

    ``animation`` picks what a glTF file plays: ``None`` its first animation, a name or an index
    (see :func:`animations`), or ``"all"`` for every one at once from time 0. ``faces`` and
    ``colors`` are ``.npy`` files that replace the scene's own; ``topology`` an ``.obj`` giving
    faces and colours to a point cache.

    Raises ``crb.InputError`` (a ``ValueError``) for a file that breaks its format or a choice
    it does not have, with the reader's message naming the file (and frame, node or entry),
    and ``OSError`` (``FileNotFoundError`` and so on) when a file cannot be read.
    """
    fspath = lambda p: None if p is None else os.fspath(p)
    positions, tris, rgb, rate = _crb.read_scene(
        os.fspath(path), animation, frame_rate, fspath(faces), fspath(colors), fspath(topology)
    )
    return Scene(positions, tris, rgb, rate)


def animations(path: PathLike) -> List[Animation]:
    """The animations of the ``.glb`` / ``.gltf`` file at ``path``, in file order (what
    ``read(path, animation=...)`` picks from); ``crb.InputError`` for other formats."""
    return [Animation(*a) for a in _crb.list_animations(os.fspath(path))]
