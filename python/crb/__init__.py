"""crb: time-varying 3D data (deforming meshes, particle simulations) compressed with a hard
bound on the position error.

Every decoded node, at every frame, is within the ``eps`` you ask for (Euclidean distance,
scene units); the encoder checks this by decoding its own output before returning it. The
work is done by the Rust encoder and decoder (on the CPU, with the GIL released).

Example::

    import numpy as np, crb
    positions = np.load("scene.npy")            # [frames, nodes, 3], float32 or float64
    data = crb.encode(positions, eps=0.01)      # the bytes of a .crb file
    decoded = crb.decode(data)                  # float32 [frames, nodes, 3]
    assert np.linalg.norm(decoded - positions, axis=-1).max() <= 0.01
    f = crb.open(data)                          # or crb.open("scene.crb")
    last = f.frame(len(f) - 1)                  # float32 [nodes, 3], any frame in O(nodes)

    s = crb.read("walk.glb", animation="Run")   # any file crb encode reads, as arrays
    data = crb.encode(s.positions, eps=0.001, faces=s.faces, colors=s.colors, frame_rate=s.frame_rate)
"""

from crb._crb import STAGES, CrbFile, EncodeReport, __version__, decode, encode, encode_report, open
from crb._errors import CrbError, EpsilonTooSmallError, FormatError, InputError, InternalError
from crb._scene import Animation, Scene, animations, read
from crb._usd import UsdScene, from_usd

__all__ = [
    "STAGES",
    "Animation",
    "CrbError",
    "CrbFile",
    "EncodeReport",
    "EpsilonTooSmallError",
    "FormatError",
    "InputError",
    "InternalError",
    "Scene",
    "UsdScene",
    "__version__",
    "animations",
    "decode",
    "encode",
    "encode_report",
    "from_usd",
    "open",
    "read",
]
