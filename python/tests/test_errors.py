"""Every error path: bad arrays and options are ValueError (crb.InputError), bad files
crb.FormatError (also a ValueError), frames out of range IndexError; never a crash."""

import json
from pathlib import Path

import numpy as np
import pytest

import crb


def test_exception_hierarchy() -> None:
    assert issubclass(crb.InputError, crb.CrbError) and issubclass(crb.InputError, ValueError)
    assert issubclass(crb.EpsilonTooSmallError, crb.InputError)
    assert issubclass(crb.FormatError, crb.CrbError) and issubclass(crb.FormatError, ValueError)
    assert issubclass(crb.InternalError, crb.CrbError) and issubclass(crb.InternalError, RuntimeError)


GOOD = np.zeros((3, 4, 3), np.float32) + np.arange(12, dtype=np.float32).reshape(1, 4, 3)


def nan_at(frame: int, node: int, value: float, dtype: type = np.float32) -> np.ndarray:
    bad = GOOD.astype(dtype)
    bad[frame, node, 1] = value
    return bad


@pytest.mark.parametrize(
    ("positions", "kwargs", "message"),
    [
        pytest.param(GOOD[0], {}, r"positions must have shape \[frames, nodes, 3\], not \[4, 3\]", id="positions-2d"),
        pytest.param(GOOD[:, :, :2], {}, r"not \[3, 4, 2\]", id="last-axis-not-3"),
        pytest.param(GOOD.tolist(), {}, "positions must be a numpy array of shape .* not list", id="list-not-array"),
        pytest.param(GOOD.astype(np.int32), {}, "positions must be float32 or float64, not int32", id="int32-positions"),
        pytest.param(GOOD.astype(np.float16), {}, "not float16", id="float16-positions"),
        pytest.param(nan_at(2, 3, np.nan), {}, "positions: frame 2, node 3: non-finite coordinate NaN", id="nan"),
        pytest.param(nan_at(1, 0, np.inf), {}, "positions: frame 1, node 0: non-finite coordinate inf", id="inf"),
        pytest.param(nan_at(0, 1, 1e300, np.float64), {}, "frame 0, node 1: non-finite coordinate inf", id="float64-overflows-float32"),
        pytest.param(np.zeros((0, 4, 3), np.float32), {}, "the scene is empty", id="no-frames"),
        pytest.param(np.zeros((2, 0, 3), np.float32), {}, "the scene is empty", id="no-nodes"),
        pytest.param(GOOD, {"eps": None}, "exactly one of eps", id="neither-eps"),
        pytest.param(GOOD, {"eps_rel": 0.01}, "exactly one of eps", id="both-eps"),
        pytest.param(GOOD, {"eps": None, "eps_rel": -1.0}, "eps_rel must be a positive number, not -1", id="negative-eps-rel"),
        pytest.param(GOOD, {"eps": -0.5}, "the error bound must be a positive number, not -0.5", id="negative-eps"),
        pytest.param(GOOD, {"eps": float("nan")}, "positive number, not NaN", id="nan-eps"),
        pytest.param(GOOD, {"profile": "fast"}, "profile must be 'default' or 'paper', not \"fast\"", id="unknown-profile"),
        pytest.param(GOOD, {"block_frames": 0}, "blocks must hold at least one frame", id="zero-block-frames"),
        pytest.param(GOOD, {"first_block_frames": 0}, "blocks must hold at least one frame", id="zero-first-block-frames"),
        pytest.param(GOOD, {"block_frames": 4, "first_block_frames": 8}, r"the first block \(8 frames\) cannot be longer than the longest block \(4 frames\)", id="first-block-longer"),
        pytest.param(GOOD, {"block_frames": -1}, "block_frames must be a frame count from 1 to 4294967295, not -1", id="negative-block-frames"),
        pytest.param(GOOD, {"first_block_frames": 2**40}, "first_block_frames must be a frame count from 1 to 4294967295, not 1099511627776", id="huge-first-block-frames"),
        pytest.param(GOOD, {"faces": np.array([[0, 1, 4]])}, "faces: face 0 refers to node 4, but there are only 4 nodes", id="face-index-out-of-range"),
        pytest.param(GOOD, {"faces": np.array([[0, 1, 2], [0, -1, 2]], np.int32)}, "face 1 refers to node -1", id="negative-face-index"),
        pytest.param(GOOD, {"faces": np.array([[0.0, 1.0, 2.0]])}, "faces must be int32, int64 or uint32, not float64", id="float-faces"),
        pytest.param(GOOD, {"faces": np.array([0, 1, 2])}, r"faces must have shape \[faces, 3\]", id="faces-1d"),
        pytest.param(GOOD, {"colors": np.zeros((3, 3), np.uint8)}, r"colors must have shape \[nodes, 3\] = \[4, 3\], not \[3, 3\]", id="colors-wrong-count"),
        pytest.param(GOOD, {"colors": np.zeros((4, 3), np.int64)}, "colors must be uint8, not int64", id="colors-not-uint8"),
    ],
)
def test_bad_arrays_and_options_are_value_errors(positions, kwargs, message) -> None:
    args = {"eps": 0.01, **kwargs}
    with pytest.raises(crb.InputError, match=message):
        crb.encode(positions, **args)
    with pytest.raises(ValueError, match=message):
        crb.encode_report(positions, **args)


REQUEST_CASES = json.loads((Path(__file__).resolve().parents[2] / "tests" / "encode_request_cases.json").read_text())["cases"]


def keyword_value(text: str) -> object:
    """A value of the shared table (text) as a caller would pass it: an int, a float, or text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


@pytest.mark.parametrize("case", REQUEST_CASES, ids=[c["id"] for c in REQUEST_CASES])
def test_bad_options_give_the_messages_the_cli_and_the_service_give(case) -> None:
    """The shared table of bad encode options (tests/encode_request_cases.json, also read by the
    command line's and the service's tests)."""
    kwargs = {name: keyword_value(value) for name, value in case["options"].items()}
    with pytest.raises(crb.InputError) as caught:
        crb.encode(GOOD, **kwargs)
    assert case["message"] in str(caught.value)


def test_an_unknown_option_is_a_type_error() -> None:
    with pytest.raises(TypeError, match='unknown option "blok_frames"; the options are eps, eps_rel, '):
        crb.encode(GOOD, eps=0.01, blok_frames=4)


def test_options_take_numpy_scalars_exactly() -> None:
    eps = np.float32(0.01)
    _, report = crb.encode_report(GOOD, eps=eps, block_frames=np.int64(2))
    assert report.eps == float(eps)


def test_eps_too_small_names_the_smallest_bound() -> None:
    with pytest.raises(crb.EpsilonTooSmallError, match="too small") as caught:
        crb.encode(GOOD + 1000, eps=1e-9)
    assert 1e-9 < caught.value.min_eps < 1e-3
    crb.encode(GOOD + 1000, eps=caught.value.min_eps * 2)


def test_progress_must_be_callable() -> None:
    with pytest.raises(TypeError, match="progress must be a callable"):
        crb.encode(GOOD, eps=0.01, progress="yes")  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def small_file() -> bytes:
    return crb.encode(GOOD, eps=0.01)


def test_every_prefix_of_a_file_is_a_format_error(small_file: bytes) -> None:
    for length in range(len(small_file)):
        with pytest.raises(crb.FormatError):
            crb.decode(small_file[:length])
        with pytest.raises(crb.FormatError):
            crb.open(small_file[:length])


def test_corrupt_and_trailing_bytes_are_format_errors(small_file: bytes) -> None:
    with pytest.raises(crb.FormatError, match="trailing bytes"):
        crb.decode(small_file + b"\0")
    with pytest.raises(crb.FormatError, match="bad signature"):
        crb.decode(b"PK\3\4" + small_file[4:])
    flipped = bytearray(small_file)
    flipped[len(flipped) // 2] ^= 0x40
    with pytest.raises(crb.FormatError):
        crb.decode(bytes(flipped))
    with pytest.raises(ValueError):
        crb.decode(b"")


def test_bad_file_on_disk_names_the_path(tmp_path, small_file: bytes) -> None:
    path = tmp_path / "cut.crb"
    path.write_bytes(small_file[:-1])
    with pytest.raises(crb.FormatError, match=r"cut\.crb: truncated file"):
        crb.open(path)
    with pytest.raises(FileNotFoundError, match="missing.crb"):
        crb.open(tmp_path / "missing.crb")
    with pytest.raises(IsADirectoryError):
        crb.open(str(tmp_path))
    with pytest.raises(TypeError, match="open\\(\\) takes a path or bytes, not int"):
        crb.open(12)  # type: ignore[arg-type]


def test_frames_out_of_range_are_index_errors(small_file: bytes) -> None:
    f = crb.open(small_file)
    for index in [3, 4, -4, 2**40]:
        with pytest.raises(IndexError, match=f"frame {index} is out of range: the file has 3 frames"):
            f.frame(index)
        with pytest.raises(IndexError):
            f[index]
