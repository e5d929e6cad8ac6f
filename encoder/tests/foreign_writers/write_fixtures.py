"""Writes VTK files with the tools other people use (meshio, VTK's own Python writers), for
encoder/tests/foreign_writers.rs, which reads them with crb and checks them against the
positions and face counts this script computed itself, written to expected.json.

Usage: python write_fixtures.py OUT_DIR (run by the Rust test with the interpreter of
target/readers-venv, made by scripts/readers-venv.sh).
"""

import json
import sys
from pathlib import Path

import meshio
import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

out = Path(sys.argv[1])
out.mkdir(parents=True, exist_ok=True)
expected = {}


def hex_block(n):
    """An n×n×n block of unit hexahedra: the (n+1)³ lattice points (x fastest) and the cells'
    corners in VTK's order (bottom face counter-clockwise seen from above, then the top)."""
    m = n + 1
    points = np.array([[x, y, z] for z in range(m) for y in range(m) for x in range(m)], dtype=np.float64)
    at = lambda x, y, z: x + m * y + m * m * z
    cells = []
    for z in range(n):
        for y in range(n):
            for x in range(n):
                bottom = [at(x, y, z), at(x + 1, y, z), at(x + 1, y + 1, z), at(x, y + 1, z)]
                cells.append(bottom + [v + m * m for v in bottom])
    return points, np.array(cells, dtype=np.int64)


def moved(points, frame):
    """Frame `frame` of a block that turns about z and rises: positions as float64."""
    a = 0.3 * frame
    c, s = np.cos(a), np.sin(a)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return points @ rot.T + np.array([0.0, 0.0, 0.25 * frame])


points, hexes = hex_block(2)

# meshio's legacy 5.1 writer, binary and ascii: point and cell data of int64 (FIELD arrays of
# vtktypeint64, which vtkio's parser does not know), float64 point data and a uint8 colour.
for binary in (True, False):
    name = "meshio_binary" if binary else "meshio_ascii"
    frames = []
    for f in range(3):
        p = moved(points, f)
        mesh = meshio.Mesh(
            p,
            [("hexahedron", hexes)],
            point_data={"id": np.arange(len(p), dtype=np.int64), "height": p[:, 2].copy()},
            cell_data={"material": [np.arange(len(hexes), dtype=np.int64) % 3]},
        )
        path = out / name / f"frame_{f:03d}.vtk"
        path.parent.mkdir(exist_ok=True)
        meshio.write(path, mesh, file_format="vtk", binary=binary)
        frames.append(p.tolist())
    expected[name] = {"frames": frames, "triangles": 48}


def vtk_grid(p, cells, cell_type):
    grid = vtk.vtkUnstructuredGrid()
    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(p, deep=True))
    grid.SetPoints(pts)
    ca = vtk.vtkCellArray()
    offsets = np.arange(0, cells.size + 1, cells.shape[1], dtype=np.int64)
    ca.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(cells.ravel().astype(np.int64), deep=True))
    grid.SetCells(cell_type, ca)
    ids = numpy_to_vtk(np.arange(len(p), dtype=np.int64), deep=True)
    ids.SetName("id")
    grid.GetPointData().AddArray(ids)
    return grid


# VTK's own writers: the legacy one (version 5.1, binary) and the XML one (inline base64,
# zlib-compressed) on the hexahedra; wedges (a cube split along x = y) and a pyramid as XML.
grid = vtk_grid(points, hexes, vtk.VTK_HEXAHEDRON)
legacy = vtk.vtkUnstructuredGridWriter()
legacy.SetFileName(str(out / "vtk_hexes.vtk"))
legacy.SetInputData(grid)
legacy.SetFileTypeToBinary()
legacy.Write()
expected["vtk_hexes.vtk"] = {"frames": [points.tolist()], "triangles": 48}

xml = vtk.vtkXMLUnstructuredGridWriter()
xml.SetFileName(str(out / "vtk_hexes.vtu"))
xml.SetInputData(grid)
xml.SetDataModeToBinary()
xml.Write()
expected["vtk_hexes.vtu"] = {"frames": [points.tolist()], "triangles": 48}

# Appended raw data, ParaView's default (vtkio reads appended data only as base64, the
# Python writers' default), zlib-compressed with UInt64 headers; then uncompressed with UInt32
# headers; and as PolyData (the block's surface through vtkGeometryFilter), uncompressed:
# PolyData always has empty Verts, Lines and Strips arrays, and vtkio cannot read an empty
# compressed array.
# Then VTK's other two compressors, LZ4 and LZMA, raw appended and inline base64.
for name, encode, configure in [
    ("vtk_raw_zlib_uint64.vtu", False, lambda w: w.SetHeaderTypeToUInt64()),
    ("vtk_raw_none_uint32.vtu", False, lambda w: (w.SetCompressorTypeToNone(), w.SetHeaderTypeToUInt32())),
    ("vtk_raw_lz4.vtu", False, lambda w: w.SetCompressorTypeToLZ4()),
    ("vtk_raw_lzma_uint64.vtu", False, lambda w: (w.SetCompressorTypeToLZMA(), w.SetHeaderTypeToUInt64())),
    ("vtk_base64_lz4.vtu", True, lambda w: (w.SetCompressorTypeToLZ4(), w.SetDataModeToBinary())),
    ("vtk_base64_lzma.vtu", True, lambda w: (w.SetCompressorTypeToLZMA(), w.SetDataModeToBinary())),
]:
    writer = vtk.vtkXMLUnstructuredGridWriter()
    writer.SetFileName(str(out / name))
    writer.SetInputData(grid)
    writer.SetEncodeAppendedData(encode)
    configure(writer)
    writer.Write()
    expected[name] = {"frames": [points.tolist()], "triangles": 48}
surface = vtk.vtkGeometryFilter()
surface.SetInputData(grid)
surface.Update()
poly = vtk.vtkXMLPolyDataWriter()
poly.SetFileName(str(out / "vtk_raw_surface.vtp"))
poly.SetInputData(surface.GetOutput())
poly.SetEncodeAppendedData(False)
poly.SetCompressorTypeToNone()
poly.Write()
surface_points = np.array([surface.GetOutput().GetPoint(i) for i in range(surface.GetOutput().GetNumberOfPoints())])
expected["vtk_raw_surface.vtp"] = {"frames": [surface_points.tolist()], "triangles": 48}

cube = np.array([[i & 1, i >> 1 & 1, i >> 2] for i in range(8)], dtype=np.float64)
wedges = np.array([[0, 3, 1, 4, 7, 5], [0, 2, 3, 4, 6, 7]], dtype=np.int64)
for name, p, cells, kind, triangles in [
    # Two wedges: their four triangles and four outer quads.
    ("vtk_wedges.vtu", cube, wedges, vtk.VTK_WEDGE, 4 + 2 * 4),
    ("vtk_pyramid.vtu", np.vstack([cube[:4], [[0.5, 0.5, 1.0]]]), np.array([[0, 1, 3, 2, 4]], dtype=np.int64), vtk.VTK_PYRAMID, 2 + 4),
]:
    xml.SetFileName(str(out / name))
    xml.SetInputData(vtk_grid(p, cells, kind))
    xml.Write()
    expected[name] = {"frames": [p.tolist()], "triangles": triangles}

(out / "expected.json").write_text(json.dumps(expected))
