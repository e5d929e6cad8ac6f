"""crb.from_usd on small stages the tests write themselves with usd-core."""

from pathlib import Path

import numpy as np
import pytest

import crb
from conftest import same_triangles

pxr = pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'crb[usd]')")
from pxr import Gf, Usd, UsdGeom  # noqa: E402


def write_stage(path: Path) -> None:
    """A quad mesh under a translated Xform, its points and the translation animated over
    time codes 1..3, and a Points prim beside it."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetTimeCodesPerSecond(24)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(3)
    xform = UsdGeom.Xform.Define(stage, "/World")
    move = xform.AddTranslateOp()
    for t in (1, 3):
        move.Set(Gf.Vec3d(10.0 * t, 0, 0), t)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Cloth")
    mesh.CreateFaceVertexCountsAttr([4, 3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 0, 2, 4])
    points = mesh.CreatePointsAttr()
    for t in (1, 2, 3):
        points.Set([Gf.Vec3f(0, 0, t), Gf.Vec3f(1, 0, 0), Gf.Vec3f(1, 1, 0), Gf.Vec3f(0, 1, 0), Gf.Vec3f(2, 2, 0)], t)
    cloud = UsdGeom.Points.Define(stage, "/Cloud")
    cloud.CreatePointsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 2, 3)])
    stage.GetRootLayer().Save()


def test_mesh_points_are_sampled_in_world_space_with_faces_fanned(tmp_path: Path) -> None:
    path = tmp_path / "anim.usda"
    write_stage(path)
    scene = crb.from_usd(path, prim="/World/Cloth")
    assert scene.positions.shape == (3, 5, 3)
    assert scene.frame_rate == 24.0
    # Time code 2 interpolates the translation between 10 and 30.
    np.testing.assert_allclose(scene.positions[:, 0], [[10, 0, 1], [20, 0, 2], [30, 0, 3]])
    np.testing.assert_array_equal(scene.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 4]])
    assert scene.faces.dtype == np.int32
    positions, faces, rate = scene
    data = crb.encode(positions, eps=0.01, faces=faces, frame_rate=rate)
    f = crb.open(data)
    assert (f.frames, f.nodes) == (3, 5)
    assert same_triangles(f.faces, faces)


def test_points_prim_without_samples_is_the_stage_range(tmp_path: Path) -> None:
    path = tmp_path / "anim.usda"
    write_stage(path)
    scene = crb.from_usd(path, prim="/Cloud")
    assert scene.positions.shape == (3, 2, 3)
    assert scene.faces is None
    np.testing.assert_allclose(scene.positions[2, 1], [1, 2, 3])


def test_ambiguous_missing_and_unsuitable_prims_are_input_errors(tmp_path: Path) -> None:
    path = tmp_path / "anim.usda"
    write_stage(path)
    with pytest.raises(crb.InputError, match="2 Mesh or Points prims"):
        crb.from_usd(path)
    with pytest.raises(crb.InputError, match="no prim at /Nope"):
        crb.from_usd(path, prim="/Nope")
    with pytest.raises(crb.InputError, match="not a Mesh or Points"):
        crb.from_usd(path, prim="/World")
    with pytest.raises(FileNotFoundError):
        crb.from_usd(tmp_path / "gone.usda")


def test_point_count_changing_over_time_names_the_frame(tmp_path: Path) -> None:
    path = tmp_path / "grow.usda"
    stage = Usd.Stage.CreateNew(str(path))
    points = UsdGeom.Points.Define(stage, "/P").CreatePointsAttr()
    points.Set([Gf.Vec3f(0, 0, 0)], 0)
    points.Set([Gf.Vec3f(0, 0, 0), Gf.Vec3f(1, 0, 0)], 5)
    stage.GetRootLayer().Save()
    with pytest.raises(crb.InputError, match="frame 1 \\(time code 5.0\\) has 2 points, but frame 0 has 1"):
        crb.from_usd(path)
