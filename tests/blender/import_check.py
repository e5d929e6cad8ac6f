"""Blender's glTF importer plays `crb export`'s file: run inside Blender by
scripts/check-blender.sh, it imports OUT.glb, evaluates the skinned mesh at several frames and
compares every vertex (in glTF's Y-up axes) with the native decode DECODED.npy; exits 1 when a
vertex is off by more than 1e-4 (float rounding; ε is far above).

    blender -b --python tests/blender/import_check.py -- OUT.glb DECODED.npy FPS
"""

import sys

import numpy

# Debian 12's Blender 3.4 glTF importer still uses `numpy.bool`, removed in NumPy 1.24.
numpy.bool = bool

import bpy  # noqa: E402

glb, decoded, fps = sys.argv[sys.argv.index("--") + 1:]
native = numpy.load(decoded)
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=glb)
scene = bpy.context.scene
(obj,) = [o for o in scene.objects if o.type == "MESH"]


def positions(frame: int) -> numpy.ndarray:
    # Key f is at f / fps seconds; Blender counts frames at its own rate from 0.
    x = frame / float(fps) * scene.render.fps
    scene.frame_set(int(x), subframe=x - int(x))
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    p = numpy.array([list(evaluated.matrix_world @ v.co) for v in mesh.vertices])
    evaluated.to_mesh_clear()
    return numpy.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)  # Blender Z-up to glTF Y-up


# The importer orders vertices its own way: match them to nodes by their frame-0 position.
first = positions(0)
match = ((first[:, None, :] - native[0][None, :, :]) ** 2).sum(-1).argmin(1)
frames = native.shape[0]
worst = 0.0
for f in [0, 1, frames // 7, frames // 2, frames - 1]:
    worst = max(worst, float(numpy.linalg.norm(positions(f) - native[f][match], axis=1).max()))
print(f"blender: {len(obj.data.vertices)} vertices of {native.shape[1]} nodes; max distance to the native decode {worst:.3g}")
sys.exit(0 if worst < 1e-4 else 1)
