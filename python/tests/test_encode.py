"""Round trips through crb.encode and crb.decode, measured here with numpy (independently of
the encoder's own check), and the encode call's threading: progress and the released GIL."""

import _thread
import signal
import threading
import time

import numpy as np
import pytest

import crb
from conftest import load_dataset, max_error, same_triangles


def test_round_trip_is_within_eps_on_the_datasets(dataset: np.ndarray) -> None:
    data, report = crb.encode_report(dataset, eps_rel=0.001)
    decoded = crb.decode(data)
    assert decoded.dtype == np.float32 and decoded.shape == dataset.shape
    measured = max_error(decoded, dataset)
    assert measured <= report.eps
    assert report.max_error == pytest.approx(measured, rel=1e-6, abs=1e-9)
    assert (report.frames, report.nodes, report.bytes) == (dataset.shape[0], dataset.shape[1], len(data))
    assert report.compression_factor == pytest.approx(dataset.size * 4 / len(data))
    assert report.rbs >= 0 and report.crbs >= 0 and report.uns >= 0 and report.seconds > 0
    assert report.backend == "cpu"
    assert [s for s, _ in report.stage_seconds] == list(crb.STAGES)


def test_eps_rel_is_a_fraction_of_the_bounding_box_diagonal(bunny: np.ndarray) -> None:
    diagonal = np.linalg.norm(bunny.reshape(-1, 3).max(0) - bunny.reshape(-1, 3).min(0))
    _, report = crb.encode_report(bunny, eps_rel=0.002)
    assert report.eps == pytest.approx(0.002 * diagonal, rel=1e-6)


def test_float64_input_keeps_the_bound_against_the_float64_values(bunny: np.ndarray) -> None:
    # Values float32 cannot hold exactly: the narrowing must be taken off eps.
    positions = bunny.astype(np.float64) + 1e-9 * np.random.default_rng(1).standard_normal(bunny.shape)
    eps = 0.005
    decoded = crb.decode(crb.encode(positions, eps=eps))
    assert max_error(decoded, positions) <= eps


@pytest.mark.parametrize(
    "layout",
    [
        lambda p: p[:, ::2, :],
        lambda p: np.asfortranarray(p),
        lambda p: p[::-1],
        lambda p: np.ascontiguousarray(p.transpose(2, 1, 0)).transpose(2, 1, 0),
    ],
    ids=["every-2nd-node", "fortran-order", "reversed-frames", "transposed-copy"],
)
def test_any_strides_encode_the_same_as_a_contiguous_copy(bunny: np.ndarray, layout) -> None:
    view = layout(bunny)
    assert not view.flags.c_contiguous
    data = crb.encode(view, eps=0.01)
    assert data == crb.encode(np.ascontiguousarray(view), eps=0.01)
    assert max_error(crb.decode(data), view) <= 0.01


def test_faces_and_colors_round_trip(mesh) -> None:
    positions, faces, colors = mesh
    f = crb.open(crb.encode(positions, eps=0.001, faces=faces, colors=colors))
    assert f.faces is not None and f.faces.dtype == np.int32
    assert same_triangles(f.faces, faces)
    assert f.colors is not None and f.colors.dtype == np.uint8
    np.testing.assert_array_equal(f.colors, colors)
    plain = crb.open(crb.encode(positions, eps=0.001))
    assert plain.faces is None and plain.colors is None
    # int32 and uint32 faces and a strided colour view are taken too.
    again = crb.open(crb.encode(positions, eps=0.001, faces=faces.astype(np.uint32), colors=np.asfortranarray(colors)))
    assert same_triangles(again.faces, faces)
    np.testing.assert_array_equal(again.colors, colors)


def test_paper_profile_round_trips(bunny: np.ndarray) -> None:
    data = crb.encode(bunny, eps=0.01, profile="paper")
    assert crb.open(data).profile == "paper"
    assert max_error(crb.decode(data), bunny) <= 0.01


def test_block_options_set_the_streamed_blocks(bunny: np.ndarray) -> None:
    # fem_bunny's 381 frames: blocks of 1, 2, 4, 8, 16, 16, … by default; 1, 2, 4, 4, … with
    # block_frames=4; 4, 4, … with both at 4. Ignoring either option would repeat a file. The
    # first assertion holds the documented defaults (16, 1).
    default = crb.encode(bunny, eps=0.01)
    assert default == crb.encode(bunny, eps=0.01, block_frames=16, first_block_frames=1)
    ramp = crb.encode(bunny, eps=0.01, block_frames=4)
    equal = crb.encode(bunny, eps=0.01, block_frames=4, first_block_frames=4)
    assert len({default, ramp, equal}) == 3
    for data in (ramp, equal):
        assert max_error(crb.decode(data), bunny) <= 0.01


def test_progress_is_called_with_every_stage_in_order(bunny: np.ndarray) -> None:
    calls: list[tuple[str, float]] = []
    crb.encode(bunny, eps=0.01, progress=lambda stage, percent: calls.append((stage, percent)))
    assert [stage for stage, _ in calls] == [*crb.STAGES, "done"]
    percents = [percent for _, percent in calls]
    assert percents[0] == 0.0 and percents[-1] == 100.0 and percents == sorted(percents)


def test_an_exception_from_progress_is_raised_by_encode(bunny: np.ndarray) -> None:
    seen: list[str] = []

    def progress(stage: str, percent: float) -> None:
        seen.append(stage)
        if stage == crb.STAGES[2]:
            raise KeyError("stop here")

    with pytest.raises(KeyError, match="stop here"):
        crb.encode(bunny, eps=0.01, progress=progress)
    assert seen == list(crb.STAGES[:3])


def test_a_progress_callback_that_releases_the_gil_does_not_deadlock(bunny: np.ndarray) -> None:
    # While the callback sleeps, the waiting thread takes the GIL to look for Ctrl-C.
    calls: list[str] = []
    crb.encode(bunny, eps=0.01, progress=lambda stage, percent: (time.sleep(0.15), calls.append(stage)))
    assert calls == [*crb.STAGES, "done"]


def test_ctrl_c_interrupts_a_running_encode() -> None:
    positions = load_dataset("sph_dragon", frames=30, node_step=4)
    # Python's own handler, also where SIGINT was inherited as ignored (a background job).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Timer(0.02, _thread.interrupt_main).start()
        start = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            crb.encode(positions, eps_rel=0.001)
            time.sleep(5)  # only reached when the encode beat the timer: the sleep is interrupted
        assert time.perf_counter() - start < 5
    finally:
        signal.signal(signal.SIGINT, previous)
    # The abandoned encode finishes in the background; the next one is unaffected.
    assert max_error(crb.decode(crb.encode(positions[:4], eps=0.01)), positions[:4]) <= 0.01


def test_encode_releases_the_gil() -> None:
    # Big enough to take a good fraction of a second on one core.
    positions = load_dataset("sph_dragon", frames=30, node_step=4)
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1

    counter = threading.Thread(target=count)
    counter.start()
    try:
        start = time.perf_counter()
        before = ticks
        crb.encode(positions, eps_rel=0.001)
        during = ticks - before
        seconds = time.perf_counter() - start
    finally:
        done.set()
        counter.join()
    # A pure-Python loop counts millions a second; had encode held the GIL it would count ~0.
    assert seconds > 0.05
    assert during > 20_000 * seconds, f"{during} ticks in {seconds:.2f} s"


def test_encodes_run_in_parallel_threads_and_agree(bunny: np.ndarray) -> None:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda eps: crb.encode(bunny, eps=eps), [0.01, 0.02, 0.01, 0.02]))
    assert results[0] == results[2] and results[1] == results[3]
    for data, eps in zip(results, [0.01, 0.02]):
        assert max_error(crb.decode(data), bunny) <= eps
