"""Type stubs of the compiled core ``crb._crb`` (``python/src/lib.rs``); import from ``crb``."""

import os
from collections.abc import Callable, Iterator
from typing import List, Literal, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

STAGES: tuple[str, ...]
"""The encoder's stages in the order they run; ``progress`` is called with each."""

class EncodeReport:
    """What an encode did: counts, size, the error measured by decoding the output, time. Its
    attributes are the encoder's report as ``crb encode --json`` prints it (and the service's
    jobs show it), so a field the encoder adds is an attribute here too."""

    nodes: int
    """Nodes of the scene."""
    frames: int
    """Frames of the scene."""
    rbs: int
    """Rigid bodies."""
    crbs: int
    """Composite rigid bodies."""
    uns: int
    """Unassigned nodes (stored as residuals)."""
    un_stored_node_frames: int
    """Node-frames stored as UN positions."""
    srbs: int
    """Small rigid bodies built from the KD-tree leaves."""
    bytes: int
    """Size of the ``.crb`` file."""
    compression_factor: float
    """frames × nodes × 12 (the scene as float32) over ``bytes``."""
    eps: float
    """The error bound the file was encoded with, scene units (``eps_rel`` resolved)."""
    max_error: float
    """Largest distance of a decoded node from the input, over all nodes and frames."""
    mean_error: float
    """Mean distance."""
    rms_error: float
    """Root mean square distance."""
    worst: list[int]
    """``[frame, node]`` of the largest distance."""
    non_finite: int
    """Node-frames whose distance is not finite (0 for any file returned)."""
    seconds: float
    """Wall time of the encode."""
    backend: str
    """What ran the heavy stages: ``"cpu"``."""
    stage_seconds: list[list[Union[str, float]]]
    """``[stage, seconds]`` per stage, in ``STAGES`` order."""
    live_crbs_per_frame: list[int]
    """Composite rigid bodies live at each frame."""
    def to_dict(self) -> dict[str, object]:
        """The fields as a new dict."""

class CrbFile:
    """A parsed ``.crb`` file (from ``crb.open``): header fields, mesh data, and any frame.
    ``len(f)`` is the frame count, ``f[i]`` is ``f.frame(i)``, and iterating yields every frame
    in order. A file whose positions fit ``open``'s ``frame_memory`` gives any frame in
    O(nodes) whatever its index; a larger one decodes the block a frame is in when asked for it
    (``window_frames``)."""

    @property
    def window_frames(self) -> Optional[int]:
        """Frames of positions held at most when the file is decoded on demand, else None."""
    @property
    def frames(self) -> int:
        """Number of frames."""
    @property
    def nodes(self) -> int:
        """Number of nodes per frame."""
    @property
    def eps(self) -> float:
        """The bound the file promises: every decoded node is within ``eps`` of the input."""
    @property
    def frame_rate(self) -> float:
        """Playback rate, frames per second."""
    @property
    def units(self) -> str:
        """Name of the scene unit."""
    @property
    def profile(self) -> Literal["default", "paper"]:
        """The profile the file was encoded with."""
    @property
    def faces(self) -> Optional[npt.NDArray[np.int32]]:
        """Triangles as an int32 ``[faces, 3]`` array of node indices, or None: those encoded, each
        with its winding, but possibly in another order and from another corner (SPEC §7)."""
    @property
    def colors(self) -> Optional[npt.NDArray[np.uint8]]:
        """Per-node RGB colours as a uint8 ``[nodes, 3]`` array, or None."""
    def frame(self, index: int) -> npt.NDArray[np.float32]:
        """Frame ``index`` (negative counts from the end) as a float32 ``[nodes, 3]`` array.
        Raises ``IndexError`` when it is out of range."""
    def __getitem__(self, index: int) -> npt.NDArray[np.float32]: ...
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[npt.NDArray[np.float32]]: ...

def encode(
    positions: npt.NDArray[Union[np.float32, np.float64]],
    eps: Optional[float] = None,
    eps_rel: Optional[float] = None,
    faces: Optional[npt.NDArray[Union[np.int32, np.int64, np.uint32]]] = None,
    colors: Optional[npt.NDArray[np.uint8]] = None,
    profile: Optional[Literal["default", "paper"]] = None,
    progress: Optional[Callable[[str, float], object]] = None,
    *,
    frame_rate: float = 30.0,
    block_frames: Optional[int] = None,
    first_block_frames: Optional[int] = None,
    units: Optional[str] = None,
    leaf_size: Optional[int] = None,
    grid: Optional[int] = None,
    low_memory: Optional[Literal["on", "off", "auto"]] = None,
    backend: Optional[Literal["cpu", "auto"]] = None,
) -> bytes:
    """Encodes ``positions`` to ``.crb`` bytes; every decoded node is within ``eps`` of its
    input at every frame (the encoder decodes its output to check before returning it).

    ``positions`` is a numpy array ``[frames, nodes, 3]``, float32 or float64 (narrowed to
    float32, the change taken off ``eps``), any strides. Give exactly one of ``eps`` (scene
    units) or ``eps_rel`` (a fraction of the bounding-box diagonal over all frames). ``faces``
    is an int32, int64 or uint32 ``[F, 3]`` array of node indices, ``colors`` a uint8
    ``[nodes, 3]`` array. ``progress(stage, percent)`` is called as each of ``STAGES`` starts
    (percent done before it), then with ``("done", 100.0)``. Encoding runs on the CPU with the
    GIL released, so other threads run meanwhile; Ctrl-C or an exception from ``progress``
    ends the call at once.

    The encode options are named and valued as the service's query string takes them
    (``crb encode``'s flags without ``--``, ``_`` for ``-``), each None or left out for its
    default, and are checked as the command line and the service check them: ``profile``
    "default" or "paper" (what Ma et al. 2014 store, for comparisons); ``block_frames`` the
    longest streamed block of frames (default 16) and ``first_block_frames`` the first (default
    1, at most ``block_frames``; the blocks between double, and a one-frame first block lets a
    player show frame 0 soonest); ``units`` (default "m", at most 32 bytes); ``leaf_size``
    (default 24) and ``grid`` (default 64), the algorithm's knobs; ``low_memory``; ``backend``
    ("cpu" or "auto": the wheel has no GPU backend).

    Raises ``crb.InputError`` (a ``ValueError``) for bad arrays or options, ``TypeError`` for an
    unknown option, and ``crb.EpsilonTooSmallError`` when float32 cannot resolve ``eps`` (see
    its ``min_eps``).
    """

def encode_report(
    positions: npt.NDArray[Union[np.float32, np.float64]],
    eps: Optional[float] = None,
    eps_rel: Optional[float] = None,
    faces: Optional[npt.NDArray[Union[np.int32, np.int64, np.uint32]]] = None,
    colors: Optional[npt.NDArray[np.uint8]] = None,
    profile: Optional[Literal["default", "paper"]] = None,
    progress: Optional[Callable[[str, float], object]] = None,
    *,
    frame_rate: float = 30.0,
    block_frames: Optional[int] = None,
    first_block_frames: Optional[int] = None,
    units: Optional[str] = None,
    leaf_size: Optional[int] = None,
    grid: Optional[int] = None,
    low_memory: Optional[Literal["on", "off", "auto"]] = None,
    backend: Optional[Literal["cpu", "auto"]] = None,
) -> tuple[bytes, EncodeReport]:
    """Encodes like ``encode`` and returns ``(data, report)``: the ``.crb`` bytes and what the
    encode did."""

def decode(data: bytes) -> npt.NDArray[np.float32]:
    """Decodes ``.crb`` bytes to a float32 ``[frames, nodes, 3]`` array.

    Safe for untrusted data: a bad file raises ``crb.FormatError`` (a ``ValueError``), and the
    decoder's memory limit caps what a file can make it allocate; ``MemoryError`` when the
    array itself does not fit (read such files frame by frame with ``crb.open``)."""

def open(source: Union[str, os.PathLike[str], bytes], frame_memory: Optional[int] = 256 << 20) -> CrbFile:
    """Opens a ``.crb`` file from a path or from ``bytes``. A file whose decoded positions take
    more than ``frame_memory`` bytes (default 256 MiB; None: no limit) is decoded on demand: its
    frame blocks are kept, reading a frame decodes its block (from a checkpoint when it is
    behind), and only a window of frames is held, so iterating costs what a whole parse does.
    A bad file raises ``crb.FormatError``, naming the path; a missing one
    ``FileNotFoundError``."""

def read_scene(
    path: str,
    animation: Union[str, int, None] = None,
    frame_rate: Optional[float] = None,
    faces: Optional[str] = None,
    colors: Optional[str] = None,
    topology: Optional[str] = None,
) -> Tuple[npt.NDArray[np.float32], Optional[npt.NDArray[np.int32]], Optional[npt.NDArray[np.uint8]], float]:
    """The core of ``crb.read``: ``(positions, faces, colors, frame_rate)``."""

def list_animations(path: str) -> List[Tuple[int, Optional[str], float]]:
    """The core of ``crb.animations``: ``(index, name, duration)`` of each animation."""
