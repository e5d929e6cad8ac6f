"""Writes the committed seed corpus of the reader fuzz targets (fuzz/corpus/read_*): small
real files of every layout each reader takes, most written by the tools users have (numpy,
VTK's own writers, meshio), so the fuzzer starts from what a stranger would upload.

Usage: target/readers-venv/bin/python fuzz/seeds/make_seeds.py (the venv that
scripts/readers-venv.sh makes, with numpy, meshio and vtk). Deterministic: rerunning it
rewrites the same files, except where a tool stamps its version.

The compressed glb seeds (read_glb/draco_by_gltf_pipeline.glb, meshopt_by_gltfpack.glb,
quantized_by_gltfpack.glb) are files that encoder/tests/foreign_writers/write_gltf_fixtures.py
has the npm tools write (draco.glb, meshopt_cc.glb, quantized_normalized.glb), copied in.
"""

import base64
import io
import json
import struct
import zipfile
from pathlib import Path

import meshio
import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

corpus = Path(__file__).resolve().parent.parent / "corpus"

# Two frames of a tetrahedron that moves: 4 nodes, its 4 faces.
tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32)
frames = np.stack([tet, tet + np.float32([0.5, 0, 0.25])])
faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int32)


def put(target, name, data):
    path = corpus / target / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def npy(arr):
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


put("read_npy", "f32.npy", npy(frames))
put("read_npy", "f64.npy", npy(frames.astype(np.float64)))
put("read_npy", "big_endian.npy", npy(frames.astype(">f4")))

# PC2: "POINTCACHE2\0", version 1, points, start frame, sample rate, samples; then float32s.
put("read_pc2", "tet.pc2", b"POINTCACHE2\0" + struct.pack("<iiffi", 1, 4, 0.0, 1.0, 2) + frames.astype("<f4").tobytes())
# MDD: big-endian frame count, point count, the frame times, then each frame's points.
put("read_mdd", "tet.mdd", struct.pack(">ii", 2, 4) + struct.pack(">2f", 0.0, 1 / 30) + frames.astype(">f4").tobytes())


def ply(points, binary):
    head = "ply\nformat {} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n" \
           "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face {}\n" \
           "property list uchar int vertex_indices\nend_header\n"
    head = head.format("binary_little_endian" if binary else "ascii", len(points), len(faces))
    if not binary:
        body = "".join(f"{x} {y} {z} 200 10 30\n" for x, y, z in points) + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
        return (head + body).encode()
    body = b"".join(struct.pack("<3f3B", *p, 200, 10, 30) for p in points) + b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    return head.encode() + body


def obj(points):
    return ("".join(f"v {x} {y} {z} 0.5 0.25 1\n" for x, y, z in points) + "f 1 3 2\nf 1 2 4\nf 1/1 4/1 3/1\nf 2 3 4\n").encode()


put("read_ply", "ascii.ply", ply(frames[0], False))
put("read_ply", "binary.ply", ply(frames[0], True))
put("read_obj", "tet.obj", obj(frames[0]))


def zipped(files, method=zipfile.ZIP_DEFLATED):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        for name, data in files:
            z.writestr(zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0)), data)
    return buf.getvalue()


put("read_zip", "ply_frames.zip", zipped([("scene/frame_2.ply", ply(frames[1], True)), ("scene/frame_1.ply", ply(frames[0], False)), ("notes.txt", b"hi")]))
put("read_zip", "obj_frames_stored.zip", zipped([(f"f{i}.obj", obj(p)) for i, p in enumerate(frames)], zipfile.ZIP_STORED))


def gltf_scene():
    """A skinned, morphing tetrahedron under a moving node: (JSON, binary buffer)."""
    weights = np.array([[1, 0, 0, 0]] * 2 + [[0.5, 0.5, 0, 0]] * 2, dtype=np.float32)
    joints = np.array([[0, 1, 0, 0]] * 4, dtype=np.uint8)
    morph = np.array([[0, 0, 0.5]] * 4, dtype=np.float32)
    ibm = np.tile(np.eye(4, dtype=np.float32).ravel(), 2)
    times = np.array([0, 0.5, 1.0], dtype=np.float32)
    moves = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], dtype=np.float32)
    turns = np.array([[0, 0, 0, 1], [0, 0, 0.7071, 0.7071], [0, 0, 1, 0]], dtype=np.float32)
    morph_weights = np.array([0, 1, 0.25], dtype=np.float32)
    parts = [tet, faces.astype(np.uint16), weights, joints, morph, ibm, times, moves, turns, morph_weights]
    blob, views = b"", []
    for p in parts:
        data = p.tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data + b"\0" * (-len(data) % 4)
    acc = lambda view, ctype, count, kind, **kw: {"bufferView": view, "componentType": ctype, "count": count, "type": kind, **kw}
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"children": [1, 2, 3], "translation": [0, 0, 1]}, {"mesh": 0, "skin": 0}, {"name": "root"}, {"translation": [0, 1, 0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "WEIGHTS_0": 2, "JOINTS_0": 3}, "indices": 1, "targets": [{"POSITION": 4}]}], "weights": [0]}],
        "skins": [{"joints": [2, 3], "inverseBindMatrices": 5}],
        "accessors": [
            acc(0, 5126, 4, "VEC3", min=[0, 0, 0], max=[1, 1, 1]), acc(1, 5123, 12, "SCALAR"), acc(2, 5126, 4, "VEC4"),
            acc(3, 5121, 4, "VEC4"), acc(4, 5126, 4, "VEC3", min=[0, 0, 0.5], max=[0, 0, 0.5]), acc(5, 5126, 2, "MAT4"),
            acc(6, 5126, 3, "SCALAR", min=[0], max=[1]), acc(7, 5126, 3, "VEC3"), acc(8, 5126, 3, "VEC4"), acc(9, 5126, 3, "SCALAR"),
        ],
        "animations": [
            {"name": "move", "samplers": [{"input": 6, "output": 7}, {"input": 6, "output": 8, "interpolation": "STEP"}],
             "channels": [{"sampler": 0, "target": {"node": 3, "path": "translation"}}, {"sampler": 1, "target": {"node": 2, "path": "rotation"}}]},
            {"name": "morph", "samplers": [{"input": 6, "output": 9}], "channels": [{"sampler": 0, "target": {"node": 1, "path": "weights"}}]},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    return doc, blob


doc, blob = gltf_scene()
text = json.dumps(doc, separators=(",", ":")).encode()
text += b" " * (-len(text) % 4)
glb = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob))
glb += struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
put("read_glb", "skinned_morphing.glb", glb)
doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
put("read_gltf", "skinned_morphing.gltf", json.dumps(doc, indent=1).encode())

# VTK: VTK's own writers (legacy ascii and binary; XML in each layout and compressor) and
# meshio's legacy 5.1 writer, on one tetrahedron.
grid = vtk.vtkUnstructuredGrid()
points = vtk.vtkPoints()
points.SetData(numpy_to_vtk(frames[0].astype(np.float64), deep=True))
grid.SetPoints(points)
cells = vtk.vtkCellArray()
cells.SetData(numpy_to_vtkIdTypeArray(np.array([0, 4], dtype=np.int64), deep=True), numpy_to_vtkIdTypeArray(np.arange(4, dtype=np.int64), deep=True))
grid.SetCells(vtk.VTK_TETRA, cells)
colors = numpy_to_vtk(np.array([[255, 0, 0]] * 4, dtype=np.uint8), deep=True)
colors.SetName("rgb")
grid.GetPointData().AddArray(colors)
scratch = corpus.parent / "target" / "seeds"
scratch.mkdir(parents=True, exist_ok=True)


def written(writer, name, configure):
    writer.SetFileName(str(scratch / name))
    writer.SetInputData(grid)
    configure(writer)
    writer.Write()
    return (scratch / name).read_bytes()


for name, binary in [("ascii.vtk", False), ("binary.vtk", True)]:
    put("read_vtk", name, written(vtk.vtkUnstructuredGridWriter(), name, lambda w: w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()))
for name, binary in [("meshio_ascii.vtk", False), ("meshio_binary.vtk", True)]:
    path = scratch / name
    meshio.write(path, meshio.Mesh(frames[0], [("tetra", np.array([[0, 1, 2, 3]]))], point_data={"id": np.arange(4, dtype=np.int64)}), file_format="vtk", binary=binary)
    put("read_vtk", name, path.read_bytes())
for name, configure in [
    ("ascii.vtu", lambda w: w.SetDataModeToAscii()),
    ("base64_zlib.vtu", lambda w: w.SetDataModeToBinary()),
    ("appended_base64.vtu", lambda w: w.SetCompressorTypeToNone()),
    ("raw_zlib_uint64.vtu", lambda w: (w.SetEncodeAppendedData(False), w.SetHeaderTypeToUInt64())),
    ("raw_lz4.vtu", lambda w: (w.SetEncodeAppendedData(False), w.SetCompressorTypeToLZ4())),
    ("raw_lzma.vtu", lambda w: (w.SetEncodeAppendedData(False), w.SetCompressorTypeToLZMA())),
    ("raw_none.vtu", lambda w: (w.SetEncodeAppendedData(False), w.SetCompressorTypeToNone())),
]:
    put("read_vtu", name, written(vtk.vtkXMLUnstructuredGridWriter(), name, configure))
put("read_vtu", "triangle.vtu", b"""<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">
<UnstructuredGrid><Piece NumberOfPoints="3" NumberOfCells="1">
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0</DataArray></Points>
<Cells><DataArray type="Int32" Name="connectivity" format="ascii">0 1 2</DataArray>
<DataArray type="Int32" Name="offsets" format="ascii">3</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">5</DataArray></Cells>
</Piece></UnstructuredGrid></VTKFile>
""")
put("read_pvd", "two_steps.pvd", b"""<?xml version="1.0"?>
<VTKFile type="Collection" version="0.1">
<Collection>
<DataSet timestep="0.5" part="0" file="frame.vtu"/>
<DataSet timestep="0" file="./frame.vtu"/>
</Collection>
</VTKFile>
""")
