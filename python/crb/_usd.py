"""USD in: a ``UsdGeom.Mesh``'s or ``UsdGeom.Points``' points at every time code, in world space,
with the mesh's faces triangulated. Pure Python over ``usd-core`` (``pip install crb[usd]``),
imported only when :func:`from_usd` is called."""

from typing import NamedTuple, Optional, Union
import os

import numpy as np

from crb._errors import InputError


class UsdScene(NamedTuple):
    """What :func:`from_usd` returns: the arguments ``crb.encode`` takes, as in
    ``crb.encode(s.positions, eps=0.01, faces=s.faces, frame_rate=s.frame_rate)``."""

    positions: np.ndarray
    """float64 ``[frames, nodes, 3]``, world space (the prim's local-to-world transform applied
    at each time code)."""
    faces: Optional[np.ndarray]
    """int32 ``[F, 3]``: the mesh's faces fanned into triangles (holes left out, left-handed
    meshes rewound), or ``None`` for points or a mesh without faces."""
    frame_rate: float
    """The stage's time codes per second."""


def from_usd(path: Union[str, "os.PathLike[str]"], prim: Optional[str] = None) -> UsdScene:
    """Reads the animated ``UsdGeom.Mesh`` or ``UsdGeom.Points`` at ``prim`` (a prim path such
    as ``"/World/Cloth"``) of the stage at ``path``; with ``prim=None`` the stage must hold
    exactly one such prim.

    Frames are the stage's time codes at which the points or any transform above the prim are
    sampled (their union, in order); a prim with no time samples gives the integer time codes
    of the stage's start..end range, or one frame when none is authored. The point count must
    be the same at every frame. Faces come from the mesh's topology at the first frame.

    Raises ``crb.InputError`` (a ``ValueError``) for a missing or unsuitable prim, differing
    point counts or bad face indices, ``OSError`` when the stage cannot be opened, and
    ``ImportError`` when ``usd-core`` is not installed.
    """
    try:
        from pxr import Usd, UsdGeom
    except ImportError as e:
        raise ImportError("crb.from_usd needs usd-core: pip install 'crb[usd]'") from e

    name = os.fspath(path)
    if not os.path.isfile(name):
        raise FileNotFoundError(2, "no such file", name)
    stage = Usd.Stage.Open(name)
    if stage is None:
        raise OSError(f"{name}: cannot open as a USD stage")
    geom = _pick_prim(stage, name, prim, UsdGeom)
    target = geom.GetPrim()
    where = f"{name}: {target.GetPath()}"
    points_attr = geom.GetPointsAttr()

    times = set(points_attr.GetTimeSamples())
    p = target
    while p and not p.IsPseudoRoot():
        xformable = UsdGeom.Xformable(p)
        if xformable:
            times.update(xformable.GetTimeSamples())
        p = p.GetParent()
    codes = sorted(times)
    if not codes and stage.HasAuthoredTimeCodeRange():
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        codes = [float(t) for t in np.arange(np.ceil(start), np.floor(end) + 1)]
    samples = [Usd.TimeCode(t) for t in codes] or [Usd.TimeCode.Default()]

    cache = UsdGeom.XformCache()
    frames = []
    for f, time in enumerate(samples):
        local = points_attr.Get(time)
        pts = np.asarray(local if local is not None else [], dtype=np.float64).reshape(-1, 3)
        if frames and len(pts) != len(frames[0]):
            at = "default" if time.IsDefault() else time.GetValue()
            raise InputError(f"{where}: frame {f} (time code {at}) has {len(pts)} points, but frame 0 has {len(frames[0])}")
        cache.SetTime(time)
        # USD matrices act on row vectors: world = [x y z 1] @ M.
        m = np.array(cache.GetLocalToWorldTransform(target), dtype=np.float64)
        frames.append(pts @ m[:3, :3] + m[3, :3])
    if not len(frames[0]):
        raise InputError(f"{where}: no points")
    positions = np.stack(frames)

    faces = None
    if isinstance(geom, UsdGeom.Mesh):
        faces = _triangles(geom, samples[0], len(positions[0]), where)
    return UsdScene(positions, faces, float(stage.GetTimeCodesPerSecond()))


def _pick_prim(stage, name: str, prim: Optional[str], UsdGeom):
    """The Mesh or Points schema of ``prim``, or of the stage's only such prim."""
    def schema(p):
        if p.IsA(UsdGeom.Mesh):
            return UsdGeom.Mesh(p)
        if p.IsA(UsdGeom.Points):
            return UsdGeom.Points(p)
        return None

    if prim is not None:
        p = stage.GetPrimAtPath(prim)
        if not p or not p.IsValid():
            raise InputError(f"{name}: no prim at {prim}")
        geom = schema(p)
        if geom is None:
            raise InputError(f"{name}: {prim} is a {p.GetTypeName() or 'typeless prim'}, not a Mesh or Points")
        return geom
    found = [g for g in (schema(p) for p in stage.Traverse()) if g is not None]
    if not found:
        raise InputError(f"{name}: no UsdGeom Mesh or Points prim")
    if len(found) > 1:
        paths = ", ".join(str(g.GetPath()) for g in found[:5])
        raise InputError(f"{name}: {len(found)} Mesh or Points prims ({paths}{', ...' if len(found) > 5 else ''}); pass prim=")
    return found[0]


def _triangles(mesh, time, nodes: int, where: str) -> Optional[np.ndarray]:
    """The mesh's faces at ``time`` fanned into int32 triangles, checked against ``nodes``."""
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
    holes = set(int(h) for h in (mesh.GetHoleIndicesAttr().Get(time) or []))
    if (counts < 0).any() or counts.sum() != len(indices):
        raise InputError(f"{where}: faceVertexCounts sum to {counts.sum()}, but there are {len(indices)} faceVertexIndices")
    bad = np.flatnonzero((indices < 0) | (indices >= nodes))
    if len(bad):
        raise InputError(f"{where}: faceVertexIndices[{bad[0]}] is {indices[bad[0]]}, but there are {nodes} points")
    from pxr import UsdGeom

    left = mesh.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
    tris = []
    start = 0
    for face, n in enumerate(counts):
        corners = indices[start:start + n]
        start += n
        if face in holes:
            continue
        for k in range(1, n - 1):
            a, b, c = corners[0], corners[k], corners[k + 1]
            tris.append((a, c, b) if left else (a, b, c))
    if not tris:
        return None
    return np.asarray(tris, dtype=np.int32)

