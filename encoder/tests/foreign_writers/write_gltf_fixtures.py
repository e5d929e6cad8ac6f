"""Writes compressed glTF files with the tools other people use, for
encoder/tests/compressed_gltf.rs: a plain GLB of an animated hierarchy (two meshes, one skinned)
written here, then

- Draco (KHR_draco_mesh_compression) by CesiumGS's gltf-pipeline, which runs Google's own
  encoder (npm draco3d);
- meshopt (EXT_meshopt_compression with KHR_mesh_quantization) by gltfpack, meshoptimizer's
  own tool, at its default and at its higher compression level;
- quantized attributes alone (KHR_mesh_quantization), integer and normalized, by gltfpack.

The positions of every vertex at every frame are computed here from the scene's definition (not
read back from any file) and written to expected.json with the files and the error each tool's
quantization may add. Both tools reorder vertices, so the test matches vertices by position.

Usage: python write_gltf_fixtures.py OUT_DIR NODE_BIN_DIR (NODE_BIN_DIR holds gltf-pipeline
and gltfpack: node_modules/.bin).
"""

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

out = Path(sys.argv[1])
bin_dir = Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)

FPS = 30
FRAMES = 16
times = np.arange(FRAMES, dtype=np.float64) / FPS


def sheet(nx, ny, origin, size):
    """A grid of nx × ny distinct vertices in the plane z = origin[2], two triangles a cell."""
    xs, ys = np.meshgrid(np.linspace(0, size[0], nx), np.linspace(0, size[1], ny))
    # A slight bump keeps positions distinct and the mesh not flat (so no tool drops an axis).
    zs = 0.05 * np.sin(3 * xs) * np.cos(2 * ys)
    p = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1) + np.asarray(origin)
    tris = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            tris += [[a, a + 1, a + nx + 1], [a, a + nx + 1, a + nx]]
    return p.astype(np.float32), np.array(tris, dtype=np.uint16)


def quat(axis, angle):
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return np.append(axis * np.sin(angle / 2), np.cos(angle / 2))


def matrix(t, q, s=(1, 1, 1)):
    x, y, z, w = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    m = np.eye(4)
    m[:3, :3] = r * np.asarray(s)
    m[:3, 3] = t
    return m


def apply(m, p):
    return p.astype(np.float64) @ m[:3, :3].T + m[:3, 3]


# Node 0 "body" (mesh 0) turns about z and moves; its child node 1 "arm" (mesh 1) swings about
# x. Node 2 holds the skinned mesh 2, whose joints are nodes 3 and 4 (4 a child of 3), which
# turn about z and x.
body_p, body_t = sheet(9, 7, (0.0, 0.0, 0.0), (0.8, 0.6))
arm_p, arm_t = sheet(6, 4, (1.0, 0.0, 0.2), (0.5, 0.3))
skin_p, skin_t = sheet(8, 3, (0.0, 1.0, 0.0), (1.4, 0.2))
# Vertices with x < 0.7 follow joint 3, those past 0.7 joint 4, blended around 0.7.
blend = np.clip((skin_p[:, 0] - 0.5) / 0.4, 0, 1)
weights = np.stack([1 - blend, blend, 0 * blend, 0 * blend], axis=1).astype(np.float32)
joints = np.tile(np.array([0, 1, 0, 0], dtype=np.uint8), (len(skin_p), 1))

body_t_keys = np.array([[0.1 * f / FRAMES, 0.05 * np.sin(f / 3), 0.0] for f in range(FRAMES)])
body_r_keys = np.array([quat((0, 0, 1), 0.6 * f / FRAMES) for f in range(FRAMES)])
arm_r_keys = np.array([quat((1, 0, 0), 0.8 * np.sin(f / 4)) for f in range(FRAMES)])
joint_r_keys = np.array([quat((0, 0, 1), 0.5 * np.sin(f / 5)) for f in range(FRAMES)])
bend_r_keys = np.array([quat((1, 0, 0), 0.4 * np.sin(f / 3)) for f in range(FRAMES)])
arm_rest_t = np.array([0.0, 0.0, 0.1])
joint1_rest_t = np.array([0.7, 1.0, 0.0])
# Inverse bind matrices: joint 3 at the origin, joint 4 at its rest place in world space.
ibm = [np.eye(4), np.linalg.inv(matrix(joint1_rest_t, quat((0, 0, 1), 0.0)))]

expected_frames = []
for f in range(FRAMES):
    body = matrix(body_t_keys[f], body_r_keys[f])
    arm = body @ matrix(arm_rest_t, arm_r_keys[f])
    j0 = matrix((0, 0, 0), joint_r_keys[f])
    j1 = j0 @ matrix(joint1_rest_t, bend_r_keys[f])
    skinned = sum(weights[:, k, None] * apply(m @ b, skin_p) for k, (m, b) in enumerate(zip((j0, j1), ibm)))
    expected_frames.append(np.concatenate([apply(body, body_p), apply(arm, arm_p), skinned]).tolist())

# The plain file.
parts = [body_p, body_t, arm_p, arm_t, skin_p, skin_t, weights, joints,
         np.stack([m.T.ravel() for m in ibm]).astype(np.float32),
         times.astype(np.float32), body_t_keys.astype(np.float32), body_r_keys.astype(np.float32),
         arm_r_keys.astype(np.float32), joint_r_keys.astype(np.float32), bend_r_keys.astype(np.float32)]
blob, views = b"", []
for p in parts:
    data = p.tobytes()
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
    blob += data + b"\0" * (-len(data) % 4)


def acc(view, ctype, count, kind, **kw):
    return {"bufferView": view, "componentType": ctype, "count": count, "type": kind, **kw}


def pos(view, p):
    return acc(view, 5126, len(p), "VEC3", min=p.min(0).tolist(), max=p.max(0).tolist())


doc = {
    "asset": {"version": "2.0"},
    "scene": 0,
    "scenes": [{"nodes": [0, 2, 3]}],
    "nodes": [
        {"name": "body", "mesh": 0, "children": [1]},
        {"name": "arm", "mesh": 1, "translation": arm_rest_t.tolist()},
        {"name": "skinned", "mesh": 2, "skin": 0},
        {"name": "joint0", "children": [4]},
        {"name": "joint1", "translation": joint1_rest_t.tolist()},
    ],
    "meshes": [
        {"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
        {"primitives": [{"attributes": {"POSITION": 2}, "indices": 3}]},
        {"primitives": [{"attributes": {"POSITION": 4, "WEIGHTS_0": 6, "JOINTS_0": 7}, "indices": 5}]},
    ],
    "skins": [{"joints": [3, 4], "inverseBindMatrices": 8}],
    "accessors": [
        pos(0, body_p), acc(1, 5123, body_t.size, "SCALAR"),
        pos(2, arm_p), acc(3, 5123, arm_t.size, "SCALAR"),
        pos(4, skin_p), acc(5, 5123, skin_t.size, "SCALAR"),
        acc(6, 5126, len(skin_p), "VEC4"), acc(7, 5121, len(skin_p), "VEC4"), acc(8, 5126, 2, "MAT4"),
        acc(9, 5126, FRAMES, "SCALAR", min=[0.0], max=[float(times[-1])]),
        acc(10, 5126, FRAMES, "VEC3"), acc(11, 5126, FRAMES, "VEC4"), acc(12, 5126, FRAMES, "VEC4"), acc(13, 5126, FRAMES, "VEC4"), acc(14, 5126, FRAMES, "VEC4"),
    ],
    "animations": [{
        "name": "move",
        "samplers": [{"input": 9, "output": o} for o in (10, 11, 12, 13, 14)],
        "channels": [
            {"sampler": 0, "target": {"node": 0, "path": "translation"}},
            {"sampler": 1, "target": {"node": 0, "path": "rotation"}},
            {"sampler": 2, "target": {"node": 1, "path": "rotation"}},
            {"sampler": 3, "target": {"node": 3, "path": "rotation"}},
            {"sampler": 4, "target": {"node": 4, "path": "rotation"}},
        ],
    }],
    "bufferViews": views,
    "buffers": [{"byteLength": len(blob)}],
}
text = json.dumps(doc, separators=(",", ":")).encode()
text += b" " * (-len(text) % 4)
glb = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob))
glb += struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
(out / "plain.glb").write_bytes(glb)

extent = float(np.ptp(np.concatenate([body_p, arm_p, skin_p]), axis=0).max())


def run(*args):
    done = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(map(str, args))} failed:\n{done.stdout}\n{done.stderr}")


# name → (command, the extensions it must use, whether it quantizes the animation too).
# Positions on a 14-bit grid over the extent move a coordinate by at most half a step, so a
# vertex by √3/2 of one (doubled here for the float rounding around it); gltfpack's 16-bit
# rotations (-ar 16) turn a vertex by under 4 / 2^16 radians of the worst case, at its reach.
step = extent / (2 ** 14 - 1)
reach = float(max(np.linalg.norm(np.asarray(f), axis=1).max() for f in expected_frames))
pack = ["-kn", "-vp", "14", "-ar", "16", "-at", "24"]
fixtures = {
    "draco.glb": (["gltf-pipeline", "-i", "plain.glb", "-o", "draco.glb", "-d", "--draco.quantizePositionBits", "14"],
                  ["KHR_draco_mesh_compression"], False),
    "meshopt.glb": (["gltfpack", "-i", "plain.glb", "-o", "meshopt.glb", "-c", *pack],
                    ["EXT_meshopt_compression", "KHR_mesh_quantization"], True),
    "meshopt_cc.glb": (["gltfpack", "-i", "plain.glb", "-o", "meshopt_cc.glb", "-cc", *pack],
                       ["EXT_meshopt_compression", "KHR_mesh_quantization"], True),
    "quantized.glb": (["gltfpack", "-i", "plain.glb", "-o", "quantized.glb", *pack], ["KHR_mesh_quantization"], True),
    "quantized_normalized.glb": (["gltfpack", "-i", "plain.glb", "-o", "quantized_normalized.glb", "-vpn", *pack],
                                 ["KHR_mesh_quantization"], True),
}
# The plain file too: the script's evaluation and crb's reader agree before any tool runs.
expected = {"frames": expected_frames, "files": {"plain.glb": {"extensions": [], "tolerance": 1e-6}}}
for name, (command, extensions, animation_quantized) in fixtures.items():
    tool, *args = command
    run(bin_dir / tool, *[str(out / a) if a.endswith(".glb") else a for a in args])
    data = (out / name).read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    used = json.loads(data[20:20 + length]).get("extensionsUsed", [])
    missing = [e for e in extensions if e not in used]
    if missing:
        sys.exit(f"{name}: {tool} did not use {missing} (it used {used})")
    tolerance = 3 ** 0.5 * step + (4 / 2 ** 16 * reach if animation_quantized else 0.0)
    expected["files"][name] = {"extensions": used, "tolerance": tolerance}
(out / "expected.json").write_text(json.dumps(expected))
