"""crb.open: header fields, frames by index and by iteration, from a path or from bytes."""

import os

import numpy as np

import crb
from conftest import max_error

def test_open_from_path_and_bytes_gives_the_same_frames(tmp_path, bunny: np.ndarray) -> None:
    data = crb.encode(bunny, eps=0.01, frame_rate=24.0)
    path = tmp_path / "bunny.crb"
    path.write_bytes(data)
    decoded = crb.decode(data)
    for source in [data, path, str(path)]:
        f = crb.open(source)
        assert (f.frames, f.nodes, len(f)) == (bunny.shape[0], bunny.shape[1], bunny.shape[0])
        assert (f.eps, f.frame_rate, f.units, f.profile) == (0.01, 24.0, "m", "default")
        frames = list(f)
        assert len(frames) == f.frames
        np.testing.assert_array_equal(np.stack(frames), decoded)
        np.testing.assert_array_equal(f.frame(5), decoded[5])
        np.testing.assert_array_equal(f[-1], decoded[-1])
        assert f.frame(0).dtype == np.float32 and f.frame(0).shape == (bunny.shape[1], 3)
    assert max_error(decoded, bunny) <= 0.01

def test_iteration_restarts_and_frames_are_independent_arrays(bunny: np.ndarray) -> None:
    f = crb.open(crb.encode(bunny[:4], eps=0.01))
    first = next(iter(f))
    first[:] = 0
    assert not np.array_equal(next(iter(f)), first)
    assert sum(1 for _ in f) == sum(1 for _ in f) == 4
    assert "CrbFile(frames=4" in repr(f)

def test_a_file_over_frame_memory_is_decoded_on_demand_and_gives_the_same_frames(bunny: np.ndarray) -> None:
    data = crb.encode(bunny, eps=0.001)
    decoded = crb.decode(data)
    assert crb.open(data).window_frames is None, "the bunny's positions fit the default"
    f = crb.open(data, frame_memory=0)
    window = f.window_frames
    assert window is not None and 0 < window < f.frames
    np.testing.assert_array_equal(np.stack(list(f)), decoded)
    for i in [f.frames - 1, 0, f.frames // 2, 1, -1, 3]:
        np.testing.assert_array_equal(f[i], decoded[i])
    assert crb.open(data, frame_memory=None).window_frames is None
