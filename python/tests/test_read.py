"""crb.read and crb.animations: scene files in, through the encoder's own readers."""

import base64
import json
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest

import crb


def two_clip_gltf(path: Path) -> None:
    """A triangle under a node that "Walk" moves along x (0 to 1 over 1 s) and "Run" along y
    (0 to 4 over 2 s)."""
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    walk_t, walk_v = np.array([0, 1], np.float32), np.array([[0, 0, 0], [1, 0, 0]], np.float32)
    run_t, run_v = np.array([0, 2], np.float32), np.array([[0, 0, 0], [0, 4, 0]], np.float32)
    parts = [tri, walk_t, walk_v, run_t, run_v]
    blob, views = b"", []
    for p in parts:
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": p.nbytes})
        blob += p.tobytes()
    kinds = ["VEC3", "SCALAR", "VEC3", "SCALAR", "VEC3"]
    accessors = [{"bufferView": i, "componentType": 5126, "count": len(p), "type": k} for i, (p, k) in enumerate(zip(parts, kinds))]
    accessors[0].update(min=[0, 0, 0], max=[1, 1, 0])
    accessors[1].update(min=[0], max=[1])
    accessors[3].update(min=[0], max=[2])
    clip = lambda name, i: {"name": name, "samplers": [{"input": i, "output": i + 1}], "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "animations": [clip("Walk", 1), clip("Run", 3)],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    }
    path.write_text(json.dumps(doc))


def test_npy_reads_with_its_companions_and_encodes_within_eps(tmp_path):
    rng = np.random.default_rng(3)
    positions = rng.random((4, 30, 3))
    faces = np.array([[0, 1, 2], [2, 3, 4]], dtype=np.int64)
    np.save(tmp_path / "scene.npy", positions)
    np.save(tmp_path / "faces.npy", faces)
    s = crb.read(tmp_path / "scene.npy", frame_rate=24)
    assert s.positions.dtype == np.float32 and s.positions.shape == (4, 30, 3)
    assert np.array_equal(s.positions, positions.astype(np.float32))
    assert s.faces.dtype == np.int32 and np.array_equal(s.faces, faces)
    assert s.colors is None and s.frame_rate == 24
    data = crb.encode(s.positions, eps=0.01, faces=s.faces, frame_rate=s.frame_rate)
    assert np.linalg.norm(crb.decode(data) - positions, axis=-1).max() <= 0.01
    assert crb.open(data).frame_rate == 24


def test_gltf_animations_are_listed_and_chosen_by_name_index_or_all(tmp_path):
    path = tmp_path / "clips.gltf"
    two_clip_gltf(path)
    assert crb.animations(path) == [crb.Animation(0, "Walk", 1.0), crb.Animation(1, "Run", 2.0)]
    walk = crb.read(path)
    assert walk.positions.shape == (31, 3, 3) and walk.frame_rate == 30
    assert np.allclose(walk.positions[-1, 0], [1, 0, 0])
    for choice in ("Run", 1):
        run = crb.read(path, animation=choice, frame_rate=10)
        assert run.positions.shape == (21, 3, 3) and np.allclose(run.positions[-1, 0], [0, 4, 0]), choice
    both = crb.read(path, animation="all", frame_rate=10)
    assert np.allclose(both.positions[10, 0], [0, 2, 0])  # the later clip wins the shared node
    with pytest.raises(crb.InputError, match=r'no animation named "Jump".*"Walk".*"Run"'):
        crb.read(path, animation="Jump")


def test_draco_compressed_glb_reads_and_encodes_within_eps():
    # Written by gltf-pipeline with Google's draco3d encoder (fuzz/seeds/make_seeds.py).
    path = Path(__file__).resolve().parents[2] / "fuzz" / "corpus" / "read_glb" / "draco_by_gltf_pipeline.glb"
    assert crb.animations(path) == [crb.Animation(0, "move", 0.5)]
    scene = crb.read(path)
    assert scene.positions.shape == (16, 111, 3) and scene.faces.shape == (154, 3)
    data = crb.encode(scene.positions, eps=0.001, faces=scene.faces)
    decoded = crb.decode(data)
    assert np.linalg.norm(decoded - scene.positions, axis=2).max() <= 0.001


def test_zip_of_obj_frames_reads_in_natural_order(tmp_path):
    path = tmp_path / "frames.zip"
    with zipfile.ZipFile(path, "w") as z:
        for f in (10, 2, 1):
            z.writestr(f"seq/frame{f}.obj", f"v {f} 0 0\nv 0 {f} 0\nv 0 0 {f}\nf 1 2 3\n")
    s = crb.read(path)
    assert s.positions[:, 0, 0].tolist() == [1, 2, 10]
    assert s.faces.tolist() == [[0, 1, 2]]


def test_bad_files_and_choices_raise_the_errors_python_callers_catch(tmp_path):
    with pytest.raises(FileNotFoundError):
        crb.read(tmp_path / "missing.npy")
    (tmp_path / "scene.npy").write_bytes(b"\x93NUMPY not really")
    with pytest.raises(crb.InputError, match="scene.npy"):
        crb.read(tmp_path / "scene.npy")
    np.save(tmp_path / "ok.npy", np.zeros((2, 3, 3), np.float32))
    with pytest.raises(crb.InputError, match="only be chosen in .glb and .gltf"):
        crb.read(tmp_path / "ok.npy", animation="Walk")
    with pytest.raises(crb.InputError, match="frame_rate must be a positive"):
        crb.read(tmp_path / "ok.npy", frame_rate=-1)
    with pytest.raises(crb.InputError, match="index from 0"):
        crb.read(tmp_path / "ok.npy", animation=-1)
    with pytest.raises(crb.InputError, match="only .glb and .gltf files hold animations"):
        crb.animations(tmp_path / "ok.npy")
