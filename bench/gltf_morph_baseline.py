"""The glTF baseline of BENCHMARKS.md's glTF section: a scene's animation baked to morph targets
(one target per frame, the frame's positions minus frame 0's; the weights animation switches
to frame t's target at t / fps, STEP), as gltfpack and most exporters would bake a vertex cache.

    python bench/gltf_morph_baseline.py DECODED.npy FACES.npy OUT.glb [--fps 30]

DECODED.npy is `crb decode x.crb -o DECODED.npy` (float32 [frames, nodes, 3]; FACES.npy is the
faces.npy written beside it). The mesh has two primitives sharing the positions and targets:
the triangles, and every node as a point (so nodes outside the faces are kept too).
"""

from __future__ import annotations

import argparse
import json
import struct

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("positions")
    ap.add_argument("faces")
    ap.add_argument("out")
    ap.add_argument("--fps", type=float, default=30.0)
    args = ap.parse_args()
    pos = np.load(args.positions).astype(np.float32)
    faces = np.load(args.faces).astype(np.uint32)
    frames, nodes, _ = pos.shape

    buffer = bytearray()
    views, accessors = [], []

    def add(array: np.ndarray, component: int, kind: str, target: int | None, minmax: bool = False) -> int:
        while len(buffer) % 4:
            buffer.append(0)
        data = np.ascontiguousarray(array).tobytes()
        view = {"buffer": 0, "byteOffset": len(buffer), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        views.append(view)
        buffer.extend(data)
        acc = {"bufferView": len(views) - 1, "componentType": component, "count": int(array.shape[0]), "type": kind}
        if minmax:
            acc["min"] = array.min(axis=0).tolist() if array.ndim > 1 else [float(array.min())]
            acc["max"] = array.max(axis=0).tolist() if array.ndim > 1 else [float(array.max())]
        accessors.append(acc)
        return len(accessors) - 1

    FLOAT, UINT = 5126, 5125
    base = add(pos[0], FLOAT, "VEC3", 34962, minmax=True)
    targets = [{"POSITION": add(pos[t] - pos[0], FLOAT, "VEC3", 34962, minmax=True)} for t in range(frames)]
    indices = add(faces.reshape(-1), UINT, "SCALAR", 34963)
    times = add(np.arange(frames, dtype=np.float32) / np.float32(args.fps), FLOAT, "SCALAR", None, minmax=True)
    weights = add(np.eye(frames, dtype=np.float32).reshape(-1), FLOAT, "SCALAR", None)

    gltf = {
        "asset": {"version": "2.0", "generator": "crb bench/gltf_morph_baseline.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{
            "primitives": [
                {"attributes": {"POSITION": base}, "indices": indices, "mode": 4, "targets": targets},
                {"attributes": {"POSITION": base}, "mode": 0, "targets": targets},
            ],
            "weights": [1.0] + [0.0] * (frames - 1),
        }],
        "animations": [{
            "samplers": [{"input": times, "output": weights, "interpolation": "STEP"}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
        }],
        "buffers": [{"byteLength": len(buffer)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    while len(buffer) % 4:
        buffer.append(0)
    total = 12 + 8 + len(text) + 8 + len(buffer)
    with open(args.out, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, total))
        f.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        f.write(struct.pack("<II", len(buffer), 0x004E4942) + bytes(buffer))
    print(f"{args.out}: {frames} morph targets of {nodes} nodes, {total} bytes")


if __name__ == "__main__":
    main()
