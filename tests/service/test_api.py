"""Every route and every error of the HTTP API contract (issue 9), over HTTP, against the real
`crb serve` binary."""

from __future__ import annotations

import io
import json
import math
import re
import socket
import struct
import time
import zipfile
import zlib
from datetime import datetime

import httpx
import numpy as np
import pytest

from conftest import (
    CRB_MAGIC,
    REPO,
    ROOMY,
    SLOW_EPS,
    STAGES,
    Server,
    assert_verifies,
    blob_files,
    descendants,
    npy_bytes,
    obj_zip_bytes,
    pc2_bytes,
    pid_alive,
    ply_bytes,
    ply_zip_bytes,
    small_scene,
    wait_until,
)

HEX32 = re.compile(r"^[0-9a-f]{32}$")
RFC3339 = re.compile(
    r"^\d{4}-\d{2}-\d{2}[Tt]\d{2}:\d{2}:\d{2}(\.\d+)?([Zz]|[+-]\d{2}:\d{2})$"
)
JOB_KEYS = {
    "id", "state", "format", "eps", "eps_rel", "profile", "block_frames", "first_block_frames",
    "backend", "animation", "frame_rate", "stage",
    "percent", "attempts", "max_attempts", "created_at", "started_at", "finished_at",
    "upload_bytes", "report", "error", "result_url",
}
REPORT_KEYS = {
    "nodes", "frames", "rbs", "crbs", "uns", "bytes", "compression_factor", "max_error",
    "seconds",
}


def is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def ts(v: str) -> datetime:
    assert isinstance(v, str) and RFC3339.match(v), f"not an RFC 3339 time: {v!r}"
    return datetime.fromisoformat(v)


def check_job(job: dict, **expect) -> dict:
    """Asserts the Job JSON's shape and types (contract), then the given field values."""
    assert JOB_KEYS <= job.keys(), f"missing keys {JOB_KEYS - job.keys()} in {job}"
    assert HEX32.match(job["id"]), job["id"]
    assert job["state"] in ("queued", "running", "done", "failed"), f"state {job['state']!r}"
    assert job["format"] in ("npy", "pc2", "zip", "glb"), job
    assert job["animation"] is None or isinstance(job["animation"], str), job
    assert job["frame_rate"] is None or is_num(job["frame_rate"]), job
    assert job["eps"] is None or is_num(job["eps"]), job
    assert job["eps_rel"] is None or is_num(job["eps_rel"]), job
    assert (job["eps"] is None) != (job["eps_rel"] is None), job
    assert job["profile"] in ("default", "paper"), job
    assert job["block_frames"] is None or isinstance(job["block_frames"], int), job
    assert job["first_block_frames"] is None or isinstance(job["first_block_frames"], int), job
    assert job["backend"] in ("cpu", "gpu", "auto"), job
    assert job["stage"] is None or job["stage"] in STAGES, f"stage {job['stage']!r} in {job}"
    assert job["percent"] is None or (is_num(job["percent"]) and 0 <= job["percent"] <= 100), job
    assert isinstance(job["attempts"], int) and isinstance(job["max_attempts"], int), job
    assert 0 <= job["attempts"] <= job["max_attempts"], job
    created = ts(job["created_at"])
    if job["started_at"] is not None:
        assert ts(job["started_at"]) >= created, job
    if job["finished_at"] is not None:
        assert job["started_at"] is not None or job["state"] == "failed", job
        assert ts(job["finished_at"]) >= created, job
    assert isinstance(job["upload_bytes"], int) and job["upload_bytes"] > 0, job
    if job["state"] == "done":
        rep = job["report"]
        assert isinstance(rep, dict) and REPORT_KEYS <= rep.keys(), job
        assert job["result_url"] == f"/v1/jobs/{job['id']}/result", job
        assert job["error"] is None, job
        assert job["finished_at"] is not None and job["started_at"] is not None, job
        assert ts(job["finished_at"]) >= ts(job["started_at"]), job
        assert job["attempts"] >= 1, job
    else:
        assert job["report"] is None, job
        assert job["result_url"] is None, job
    if job["state"] == "failed":
        assert isinstance(job["error"], str) and job["error"].strip(), job
        assert "\n" not in job["error"], job
        assert job["finished_at"] is not None, job
    else:
        assert job["error"] is None, job
    if job["state"] == "queued":
        assert job["stage"] is None and job["finished_at"] is None, job
    for k, v in expect.items():
        assert job[k] == v, f"{k}: expected {v!r}, got {job[k]!r} in {job}"
    return job


def check_error(r: httpx.Response, status: int) -> str:
    assert r.status_code == status, (
        f"{r.request.method} {r.request.url} -> expected {status}, got {r.status_code}: "
        f"{r.text[:300]}"
    )
    assert r.headers.get("access-control-allow-origin") == "*", dict(r.headers)
    try:
        body = r.json()
    except ValueError:
        raise AssertionError(f"error body is not JSON: {r.text[:300]!r}") from None
    assert isinstance(body, dict) and set(body) == {"error"}, body
    assert isinstance(body["error"], str) and body["error"].strip(), body
    assert "\n" not in body["error"], body
    return body["error"]


def metrics(s: Server, headers=None) -> dict[str, float]:
    r = s.client.get("/metrics", headers=headers)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain"), r.headers
    out = {}
    for line in r.text.splitlines():
        if not line or line.startswith("#"):
            continue
        name, _, value = line.rpartition(" ")
        out[name.replace(" ", "")] = float(value)
    return out


def read_events(s: Server, job_id: str, on_first=None, timeout: float = 120) -> list[dict]:
    """Reads /v1/jobs/{id}/events to its end; returns [{"event":..., "data":...}, ...].
    `on_first` is called once the first event has arrived."""
    events: list[dict] = []
    deadline = time.monotonic() + timeout
    with s.client.stream("GET", f"/v1/jobs/{job_id}/events", timeout=timeout) as r:
        assert r.status_code == 200, r.read()
        assert r.headers["content-type"].startswith("text/event-stream"), r.headers
        assert r.headers.get("access-control-allow-origin") == "*", r.headers
        cur: dict = {}
        for line in r.iter_lines():
            assert time.monotonic() < deadline, f"event stream still open after {timeout} s"
            if line == "":
                if "data" in cur or "event" in cur:
                    events.append(cur)
                    if len(events) == 1 and on_first is not None:
                        on_first()
                cur = {}
                continue
            if line.startswith(":"):
                continue
            field, _, value = line.partition(":")
            value = value[1:] if value.startswith(" ") else value
            if field == "data":
                cur["data"] = cur["data"] + "\n" + value if "data" in cur else value
            else:
                cur[field] = value
        if "data" in cur or "event" in cur:
            events.append(cur)
    return events


# ------------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    """A server that accepts jobs and runs none: for the 400s, 404s and 422s."""
    s = Server(tmp_path_factory.mktemp("front"), ["--workers", "0"])
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture(scope="module")
def medium(tmp_path_factory):
    arr = small_scene(frames=8, nodes=3000)
    path = tmp_path_factory.mktemp("medium") / "medium.npy"
    np.save(path, arr)
    return path, path.read_bytes()


@pytest.fixture(scope="module")
def done_job(tmp_path_factory, medium):
    """A server with one finished job; yields (server, job, result bytes)."""
    s = Server(tmp_path_factory.mktemp("done"), ["--workers", "1"])
    try:
        job = s.submit(medium[1], "npy", eps=0.005)
        job = s.wait(job["id"])
        assert job["state"] == "done", job
        r = s.client.get(f"/v1/jobs/{job['id']}/result")
        assert r.status_code == 200, r.text
        yield s, job, r.content
    finally:
        s.stop()


def total(s: Server) -> int:
    r = s.client.get("/v1/jobs")
    assert r.status_code == 200, r.text
    return r.json()["total"]


# ------------------------------------------------------------------------------------------
# POST /v1/jobs: every input format, encoded and verified


def test_post_npy_float32_encodes_and_verifies(start_server, tiny, tmp_path):
    path, body, arr = tiny
    s = start_server("--workers", "1")
    r = s.post(body, "npy", eps=0.01)
    assert r.status_code == 202, r.text
    job = check_job(r.json(), format="npy", eps=0.01, eps_rel=None, profile="default",
                    block_frames=None, upload_bytes=len(body), max_attempts=3)
    assert job["state"] in ("queued", "running"), job
    assert r.headers["location"] == f"/v1/jobs/{job['id']}", r.headers
    assert r.headers.get("access-control-allow-origin") == "*", r.headers
    assert r.headers["content-type"].startswith("application/json"), r.headers

    assert check_job(s.job(job["id"]))["id"] == job["id"]
    done = check_job(s.wait(job["id"]), state="done", attempts=1)
    rep = done["report"]
    assert rep["frames"] == arr.shape[0] and rep["nodes"] == arr.shape[1], rep
    assert 0 <= rep["max_error"] <= 0.01, rep
    assert all(isinstance(rep[k], int) and rep[k] >= 0 for k in ("rbs", "crbs", "uns")), rep
    assert is_num(rep["seconds"]) and rep["seconds"] >= 0, rep
    crb = s.result(job["id"])
    assert rep["bytes"] == len(crb), (rep, len(crb))
    assert math.isclose(rep["compression_factor"], arr.size * 4 / len(crb), rel_tol=1e-3), rep
    v = assert_verifies(crb, path, 0.01, tmp_path)
    assert math.isclose(v["max_error"], rep["max_error"], rel_tol=1e-3, abs_tol=1e-9), (v, rep)


def test_post_npy_float64(start_server, tmp_path):
    arr = small_scene(frames=5, nodes=150).astype(np.float64) + 1e-7
    path = tmp_path / "f64.npy"
    np.save(path, arr)
    s = start_server("--workers", "1")
    job = check_job(s.submit(path.read_bytes(), "npy", eps=0.002), eps=0.002)
    done = check_job(s.wait(job["id"]), state="done")
    assert (done["report"]["frames"], done["report"]["nodes"]) == (5, 150), done
    # verify measures a float64 original in float64
    assert_verifies(s.result(job["id"]), path, 0.002, tmp_path)


# A real Draco-compressed glb (gltf-pipeline, Google's draco3d encoder): an animated skinned
# hierarchy of 111 vertices, one clip "move" of 0.5 s (see fuzz/seeds/make_seeds.py).
DRACO_GLB = REPO / "fuzz" / "corpus" / "read_glb" / "draco_by_gltf_pipeline.glb"


def test_post_glb_draco_encodes_its_animation_within_eps(start_server, tmp_path):
    s = start_server("--workers", "1")
    body = DRACO_GLB.read_bytes()
    job = check_job(s.submit(body, "glb", eps=0.001, animation="move"), eps=0.001, animation="move", frame_rate=None)
    done = check_job(s.wait(job["id"]), state="done", attempts=1)
    assert (done["report"]["frames"], done["report"]["nodes"]) == (16, 111), done["report"]
    path = tmp_path / "scene.glb"
    path.write_bytes(body)
    assert_verifies(s.result(job["id"]), path, 0.001, tmp_path)
    # Sampled at another rate: 0.5 s at 15 fps is frames 0..7 and one more at the last key.
    slow = s.wait(s.submit(body, "glb", eps=0.001, frame_rate=15)["id"])
    assert slow["state"] == "done" and slow["report"]["frames"] == 9, slow
    assert_verifies(s.result(slow["id"]), path, 0.001, tmp_path)  # verify samples at the file's rate


def test_glb_upload_errors_name_the_problem(front):
    body = DRACO_GLB.read_bytes()
    before = total(front)
    message = check_error(front.post(body, "glb", eps=0.01, animation="Walk"), 422)
    assert "no animation named \"Walk\"" in message and "move" in message, message
    # A buffer in another file would be read from beside the upload: refused.
    (length,) = struct.unpack_from("<I", body, 12)
    doc = json.loads(body[20 : 20 + length])
    doc["buffers"][0]["uri"] = "neighbour.bin"
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    external = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text)) + struct.pack("<II", len(text), 0x4E4F534A) + text
    message = check_error(front.post(external, "glb", eps=0.01), 422)
    assert 'uri "neighbour.bin" names another file' in message, message
    assert total(front) == before, "a rejected POST created a job"


def test_post_pc2(start_server, tiny, tmp_path):
    path, _, arr = tiny
    s = start_server("--workers", "1")
    body = pc2_bytes(arr, start=1.0, rate=1.0)
    job = check_job(s.submit(body, "pc2", eps=0.01), format="pc2", upload_bytes=len(body))
    done = check_job(s.wait(job["id"]), state="done")
    assert (done["report"]["frames"], done["report"]["nodes"]) == arr.shape[:2], done
    assert_verifies(s.result(job["id"]), path, 0.01, tmp_path)


@pytest.mark.parametrize("ascii_", [False, True], ids=["binary-ply", "ascii-ply"])
def test_post_zip_of_ply_frames(start_server, tiny, tmp_path, ascii_):
    path, _, arr = tiny
    s = start_server("--workers", "1")
    body = ply_zip_bytes(arr, ascii_=ascii_)
    job = check_job(s.submit(body, "zip", eps=0.01), format="zip")
    done = check_job(s.wait(job["id"]), state="done")
    assert (done["report"]["frames"], done["report"]["nodes"]) == arr.shape[:2], done
    # frames were zipped in reverse order: the server must sort them by name
    assert_verifies(s.result(job["id"]), path, 0.01, tmp_path)


def test_post_zip_of_obj_frames(start_server, tiny, tmp_path):
    path, _, arr = tiny
    s = start_server("--workers", "1")
    job = check_job(s.submit(obj_zip_bytes(arr), "zip", eps=0.01), format="zip")
    done = check_job(s.wait(job["id"]), state="done")
    assert (done["report"]["frames"], done["report"]["nodes"]) == arr.shape[:2], done
    assert_verifies(s.result(job["id"]), path, 0.01, tmp_path)


def frame_blocks(crb: bytes) -> list[tuple[int, int]]:
    """(first frame, frame count) of each FRAM section. SPEC §3: a 12-byte preamble, then
    sections of a u32 length, a 4-byte type, the payload and a CRC; §3.1: a body is a codec
    byte (0 stored, 1 raw deflate), the varint decoded length, the data; §11: a FRAM body
    starts with its first frame and frame count, varints (unsigned LEB128)."""
    def varint(data: bytes, at: int) -> tuple[int, int]:
        value = shift = 0
        while True:
            byte = data[at]
            value |= (byte & 0x7F) << shift
            at, shift = at + 1, shift + 7
            if byte < 0x80:
                return value, at
    blocks, at = [], 12
    while at + 8 <= len(crb):
        length = int.from_bytes(crb[at:at + 4], "little")
        if crb[at + 4:at + 8] == b"FRAM":
            payload = crb[at + 8:at + 8 + length]
            data = payload[varint(payload, 1)[1]:]
            if payload[0] == 1:
                data = zlib.decompressobj(-15).decompress(data)
            first, after = varint(data, 0)
            blocks.append((first, varint(data, after)[0]))
        at += 12 + length
    return blocks


def test_post_options_are_echoed_and_used(start_server, tiny, tmp_path):
    path, body, arr = tiny
    s = start_server("--workers", "1")
    job = check_job(
        s.submit(body, "npy", eps=0.01, profile="paper", block_frames=2, backend="cpu"),
        profile="paper", block_frames=2, first_block_frames=None, backend="cpu", eps=0.01,
    )
    done = check_job(s.wait(job["id"]), state="done", profile="paper", block_frames=2,
                     backend="cpu")
    assert_verifies(s.result(job["id"]), path, 0.01, tmp_path)
    assert done["report"]["frames"] == arr.shape[0]


def test_post_block_options_shape_the_blocks(start_server, tmp_path):
    arr = small_scene(frames=12)
    path = tmp_path / "twelve.npy"
    np.save(path, arr)
    s = start_server("--workers", "1")
    cases = [  # (query, the FRAM blocks' frame counts)
        ({}, [1, 2, 4, 5]),
        ({"block_frames": 4, "first_block_frames": 2}, [2, 4, 4, 2]),
        ({"block_frames": 3, "first_block_frames": 3}, [3, 3, 3, 3]),
    ]
    for query, counts in cases:
        job = check_job(s.submit(path.read_bytes(), "npy", eps=0.01, backend="cpu", **query),
                        first_block_frames=query.get("first_block_frames"))
        check_job(s.wait(job["id"]), state="done")
        crb = s.result(job["id"])
        assert_verifies(crb, path, 0.01, tmp_path)
        blocks = frame_blocks(crb)
        assert [count for _, count in blocks] == counts, (query, blocks)
        assert [first for first, _ in blocks] == [sum(counts[:i]) for i in range(len(counts))]


def test_post_eps_rel(start_server, tiny, tmp_path):
    path, body, arr = tiny
    s = start_server("--workers", "1")
    job = check_job(s.submit(body, "npy", eps_rel=0.002), eps=None, eps_rel=0.002)
    check_job(s.wait(job["id"]), state="done", eps_rel=0.002)
    flat = arr.reshape(-1, 3).astype(np.float64)
    diag = float(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0)))
    v = assert_verifies(s.result(job["id"]), path, 0.002 * diag * (1 + 1e-6), tmp_path)
    assert math.isclose(v["eps"], 0.002 * diag, rel_tol=1e-3), (v, diag)


def test_chunked_upload_without_content_length(start_server, tiny):
    _, body, _ = tiny
    s = start_server("--workers", "0")

    def gen():
        for i in range(0, len(body), 1000):
            yield body[i : i + 1000]

    r = s.client.post("/v1/jobs", params={"format": "npy", "eps": 0.01}, content=gen())
    assert r.status_code == 202, r.text
    check_job(r.json(), upload_bytes=len(body))


# ------------------------------------------------------------------------------------------
# GET /v1/jobs/{id}, GET /v1/jobs (paging)


@pytest.mark.parametrize(
    "job_id",
    ["0123456789abcdef0123456789abcdef", "nothex", "0" * 31, "g" * 32, "0" * 33,
     "..%2Fjobs.sqlite3"],
)
def test_unknown_or_malformed_id_is_404(front, job_id):
    for path in (f"/v1/jobs/{job_id}", f"/v1/jobs/{job_id}/result", f"/v1/jobs/{job_id}/events"):
        check_error(front.client.get(path), 404)
    check_error(front.client.delete(f"/v1/jobs/{job_id}"), 404)


def test_list_paging(start_server, tiny):
    _, body, _ = tiny
    s = start_server("--workers", "0")
    ids = []
    for _ in range(3):
        ids.append(s.submit(body, "npy", eps=0.01)["id"])
        time.sleep(0.01)  # distinct created_at (ordering), not a timing assertion
    newest_first = ids[::-1]

    r = s.client.get("/v1/jobs")
    assert r.status_code == 200, r.text
    page = r.json()
    assert set(page) >= {"jobs", "total", "limit", "offset"}, page
    assert (page["total"], page["limit"], page["offset"]) == (3, 50, 0), page
    assert [j["id"] for j in page["jobs"]] == newest_first
    for j in page["jobs"]:
        check_job(j, state="queued")

    page = s.client.get("/v1/jobs", params={"limit": 2}).json()
    assert (page["total"], page["limit"], page["offset"]) == (3, 2, 0), page
    assert [j["id"] for j in page["jobs"]] == newest_first[:2]

    page = s.client.get("/v1/jobs", params={"limit": 2, "offset": 2}).json()
    assert (page["total"], page["limit"], page["offset"]) == (3, 2, 2), page
    assert [j["id"] for j in page["jobs"]] == newest_first[2:]

    page = s.client.get("/v1/jobs", params={"limit": 1, "offset": 1}).json()
    assert [j["id"] for j in page["jobs"]] == [newest_first[1]]

    page = s.client.get("/v1/jobs", params={"offset": 10}).json()
    assert page["jobs"] == [] and page["total"] == 3, page

    page = s.client.get("/v1/jobs", params={"limit": 1000}).json()
    assert page["limit"] == 1000 and len(page["jobs"]) == 3, page

    for bad in ({"limit": 0}, {"limit": 1001}, {"limit": -1}, {"limit": "x"}, {"offset": -1},
                {"offset": "x"}):
        check_error(s.client.get("/v1/jobs", params=bad), 400)


# ------------------------------------------------------------------------------------------
# DELETE /v1/jobs/{id}


def test_delete_queued_job(start_server, tiny):
    _, body, _ = tiny
    s = start_server("--workers", "0")
    keep = s.submit(body, "npy", eps=0.01)["id"]
    keep_files = set(blob_files(s.blobs))
    job = s.submit(body, "npy", eps=0.01)["id"]
    files = set(blob_files(s.blobs)) - keep_files
    assert files, f"the upload of {job} is not under {s.blobs}"

    r = s.client.delete(f"/v1/jobs/{job}")
    assert r.status_code == 204, r.text
    assert r.content == b""
    assert r.headers.get("access-control-allow-origin") == "*"
    check_error(s.client.get(f"/v1/jobs/{job}"), 404)
    check_error(s.client.get(f"/v1/jobs/{job}/result"), 404)
    check_error(s.client.delete(f"/v1/jobs/{job}"), 404)
    assert set(blob_files(s.blobs)) == keep_files, "the deleted job's files are still there"
    page = s.client.get("/v1/jobs").json()
    assert page["total"] == 1 and [j["id"] for j in page["jobs"]] == [keep], page


def test_delete_running_job_cancels_it(start_server, slow_scene, tiny, tmp_path):
    _, body = slow_scene
    s = start_server("--workers", "1", *ROOMY)
    job = s.submit(body, "npy", eps=SLOW_EPS)["id"]
    running = s.wait(job, states=("running", "done", "failed"))
    assert running["state"] == "running", f"expected running, got {running}"
    check_error(s.client.get(f"/v1/jobs/{job}/result"), 404)  # not done yet
    kids = wait_until(lambda: descendants(s.pid), 30, "the encode child process")
    assert blob_files(s.blobs), "no upload under blobs/"

    r = s.client.delete(f"/v1/jobs/{job}")
    assert r.status_code == 204, r.text
    check_error(s.client.get(f"/v1/jobs/{job}"), 404)
    wait_until(lambda: not any(pid_alive(k) for k in kids), 30,
               f"the cancelled encode ({kids}) to end")
    wait_until(lambda: not blob_files(s.blobs), 30, "the cancelled job's files to go")
    assert s.client.get("/v1/jobs").json()["total"] == 0
    # the worker is free again
    path, small, _ = tiny
    nxt = s.submit(small, "npy", eps=0.01)["id"]
    check_job(s.wait(nxt), state="done")
    assert_verifies(s.result(nxt), path, 0.01, tmp_path)


# ------------------------------------------------------------------------------------------
# 400: bad query


@pytest.mark.parametrize(
    "params",
    [
        {"format": "npy"},
        {"format": "npy", "eps": 0.01, "eps_rel": 0.01},
        {"format": "npy", "eps": 0},
        {"format": "npy", "eps": -0.5},
        {"format": "npy", "eps": "abc"},
        {"format": "npy", "eps": "nan"},
        {"format": "npy", "eps_rel": 0},
        {"format": "npy", "eps_rel": -1},
        {"format": "obj", "eps": 0.01},
        {"eps": 0.01},
        {"format": "npy", "eps": 0.01, "profile": "fast"},
        {"format": "npy", "eps": 0.01, "backend": "tpu"},
        {"format": "npy", "eps": 0.01, "block_frames": "x"},
        {"format": "npy", "eps": 0.01, "first_block_frames": 0},
        {"format": "npy", "eps": 0.01, "first_block_frames": 17},
        {"format": "npy", "eps": 0.01, "block_frames": 4, "first_block_frames": 8},
        {"format": "npy", "eps": 0.01, "animation": "Walk"},
        {"format": "glb", "eps": 0.01, "animation": "x" * 300},
        {"format": "glb", "eps": 0.01, "frame_rate": 0},
        {"format": "glb", "eps": 0.01, "frame_rate": "fast"},
        {"format": "npy", "eps": 0.01, "frame_rate": "inf"},
    ],
    ids=lambda p: "&".join(f"{k}={v}" for k, v in p.items()),
)
def test_bad_query_is_400(front, tiny, params):
    _, body, _ = tiny
    before = total(front)
    check_error(front.client.post("/v1/jobs", params=params, content=body), 400)
    assert total(front) == before, "a rejected POST created a job"


# The shared table of bad encode options (tests/encode_request_cases.json, also read by the
# command line's and the Python package's tests).
REQUEST_CASES = json.loads((REPO / "tests" / "encode_request_cases.json").read_text())["cases"]


@pytest.mark.parametrize("case", REQUEST_CASES, ids=[c["id"] for c in REQUEST_CASES])
def test_bad_encode_options_are_400_with_the_messages_the_cli_and_python_give(front, case):
    before = total(front)
    message = check_error(front.post(b"not read", "npy", **case["options"]), 400)
    assert case["message"] in message, (case, message)
    assert total(front) == before, "a rejected POST created a job"


def test_an_unknown_encode_option_is_400_naming_the_known_ones(front):
    message = check_error(front.post(b"not read", "npy", eps=0.01, blok_frames=4), 400)
    assert message.startswith('unknown option "blok_frames"; the options are eps, eps_rel, '), message


# ------------------------------------------------------------------------------------------
# 413: body over --max-upload


def raw_request(port: int, head: str, body: bytes, timeout: float = 20) -> bytes:
    """Sends `head` and `body` (only part of what Content-Length announces), then reads what
    the server answers without sending more."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(head.encode() + body)
        data = b""
        deadline = time.monotonic() + timeout
        while b"\r\n\r\n" not in data or not _complete(data):
            assert time.monotonic() < deadline, f"no full answer in {timeout} s: {data!r}"
            try:
                chunk = sock.recv(65536)
            except socket.timeout:
                raise AssertionError(f"no answer in {timeout} s: {data!r}") from None
            except ConnectionResetError:
                break
            if not chunk:
                break
            data += chunk
        return data


def _complete(data: bytes) -> bool:
    head, _, rest = data.partition(b"\r\n\r\n")
    if re.search(rb"(?im)^transfer-encoding:\s*chunked", head):
        return rest.endswith(b"0\r\n\r\n")
    m = re.search(rb"(?im)^content-length:\s*(\d+)", head)
    return m is not None and len(rest) >= int(m.group(1))


def _body(answer: bytes) -> bytes:
    head, _, rest = answer.partition(b"\r\n\r\n")
    if not re.search(rb"(?im)^transfer-encoding:\s*chunked", head):
        return rest
    out = b""
    while rest:
        size, _, rest = rest.partition(b"\r\n")
        n = int(size.split(b";")[0], 16)
        if n == 0:
            break
        out, rest = out + rest[:n], rest[n + 2 :]
    return out


def test_over_max_upload_is_413_before_the_body_is_read(start_server):
    s = start_server("--workers", "0", "--max-upload", "1000")
    head = (
        "POST /v1/jobs?format=npy&eps=0.01 HTTP/1.1\r\n"
        f"Host: 127.0.0.1:{s.port}\r\n"
        "Content-Type: application/octet-stream\r\n"
        "Content-Length: 50000000\r\n\r\n"
    )
    answer = raw_request(s.port, head, b"\x93NUMPY" + b"\0" * 100)
    status_line = answer.split(b"\r\n", 1)[0]
    assert re.match(rb"HTTP/1\.[01] 413\b", status_line), answer[:500]
    head_part = answer.partition(b"\r\n\r\n")[0]
    assert re.search(rb"(?im)^access-control-allow-origin:\s*\*", head_part), head_part
    assert json.loads(_body(answer))["error"], answer
    assert total(s) == 0


def test_max_upload_limit(start_server):
    s = start_server("--workers", "0", "--max-upload", "1000")
    ok = npy_bytes(small_scene(frames=2, nodes=36))
    assert len(ok) <= 1000
    r = s.post(ok, "npy", eps=0.01)
    assert r.status_code == 202, r.text
    check_error(s.post(ok + b"\0" * (1001 - len(ok)), "npy", eps=0.01), 413)

    def gen():
        for _ in range(4):
            yield b"\0" * 600

    check_error(s.client.post("/v1/jobs", params={"format": "npy", "eps": 0.01}, content=gen()),
                413)
    assert total(s) == 1


# ------------------------------------------------------------------------------------------
# 422: the scene is bad, seen from its header


def _npy_with(descr: str, shape: tuple, fortran=False) -> bytes:
    header = repr({"descr": descr, "fortran_order": fortran, "shape": shape}).encode()
    pad = 64 - (10 + len(header) + 1) % 64
    header += b" " * pad + b"\n"
    n = int(np.prod(shape)) * np.dtype(descr).itemsize
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\0" * n


def _zip_of(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


def _zip_with_bad_deflate() -> bytes:
    """A zip whose one frame's deflate stream starts with a block of the reserved type."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("f0.ply", ply_bytes(small_scene()[0]))
    data = bytearray(buf.getvalue())
    start = 30 + len("f0.ply")  # the entry's data follows its 30-byte local header and name
    data[start:start + 4] = b"\xff" * 4
    return bytes(data)


BAD_SCENES = {
    "npy-not-npy": ("npy", b"this is not a .npy file at all" * 10),
    "npy-truncated-header": ("npy", b"\x93NUMPY\x01\x00\x76\x00{'descr': '<f4'"),
    "npy-2d": ("npy", npy_bytes(np.zeros((4, 200), np.float32))),
    "npy-4d": ("npy", npy_bytes(np.zeros((4, 20, 3, 1), np.float32))),
    "npy-xy-only": ("npy", npy_bytes(np.zeros((4, 200, 2), np.float32))),
    "npy-int32": ("npy", npy_bytes(np.zeros((4, 200, 3), np.int32))),
    "npy-float16": ("npy", _npy_with("<f2", (4, 200, 3))),
    "npy-complex": ("npy", _npy_with("<c8", (4, 200, 3))),
    "pc2-bad-magic": ("pc2", b"POINTCACHE3\0" + b"\x01\0\0\0" + b"\0" * 200),
    "pc2-short-header": ("pc2", b"POINTCACHE2\0\x01\0"),
    "pc2-is-npy": ("pc2", npy_bytes(small_scene())),
    "zip-not-zip": ("zip", b"PK but not really a zip archive" * 20),
    "zip-is-npy": ("zip", npy_bytes(small_scene())),
    "zip-no-ply": ("zip", _zip_of({"readme.txt": b"no frames here", "a.csv": b"1,2,3"})),
    "zip-empty-archive": ("zip", _zip_of({})),
    "zip-bad-deflate": ("zip", _zip_with_bad_deflate()),
    "npy-empty-body": ("npy", b""),
    "pc2-empty-body": ("pc2", b""),
    "zip-empty-body": ("zip", b""),
    "glb-not-glb": ("glb", b"glTF but not really a binary glTF file" * 8),
    "glb-is-npy": ("glb", npy_bytes(small_scene())),
    "glb-cut-short": ("glb", DRACO_GLB.read_bytes()[:3000]),
    "glb-empty-body": ("glb", b""),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_is_422(front, case):
    fmt, body = BAD_SCENES[case]
    before = total(front)
    check_error(front.post(body, fmt, eps=0.01), 422)
    assert total(front) == before, "a rejected POST created a job"


def test_glb_over_max_node_frames_is_422(start_server):
    # 111 vertices × 16 frames = 1,776 node-frames.
    s = start_server("--workers", "0", "--max-node-frames", "1776")
    assert s.post(DRACO_GLB.read_bytes(), "glb", eps=0.01).status_code == 202
    message = check_error(s.post(DRACO_GLB.read_bytes(), "glb", eps=0.01, frame_rate=60), 422)
    assert "--max-node-frames 1776" in message, message


@pytest.mark.parametrize("fmt", ["npy", "pc2", "zip"])
def test_over_max_node_frames_is_422(start_server, fmt):
    s = start_server("--workers", "0", "--max-node-frames", "1000")
    enc = {"npy": npy_bytes, "pc2": pc2_bytes, "zip": ply_zip_bytes}[fmt]
    at_limit = small_scene(frames=4, nodes=250)  # 1000 node-frames: not over
    over = small_scene(frames=4, nodes=251)
    r = s.post(enc(at_limit), fmt, eps=0.01)
    assert r.status_code == 202, r.text
    check_error(s.post(enc(over), fmt, eps=0.01), 422)
    assert total(s) == 1


# ------------------------------------------------------------------------------------------
# 503: queue full


def test_queue_full_is_503_with_retry_after(start_server, tiny):
    _, body, _ = tiny
    s = start_server("--workers", "0", "--max-queued", "2")
    a = s.submit(body, "npy", eps=0.01)["id"]
    s.submit(body, "npy", eps=0.01)
    r = s.post(body, "npy", eps=0.01)
    check_error(r, 503)
    assert re.fullmatch(r"\d+", r.headers.get("retry-after", "")), dict(r.headers)
    assert int(r.headers["retry-after"]) >= 1
    assert total(s) == 2
    assert s.client.delete(f"/v1/jobs/{a}").status_code == 204
    assert s.post(body, "npy", eps=0.01).status_code == 202


# ------------------------------------------------------------------------------------------
# jobs that fail


def test_scene_rejected_by_the_encoder_fails_with_its_message(start_server, tiny):
    arr = tiny[2].copy()
    arr[2, 17, 1] = np.nan
    s = start_server("--workers", "1")
    job = s.submit(npy_bytes(arr), "npy", eps=0.01)["id"]
    failed = check_job(s.wait(job), state="failed", attempts=1)
    assert failed["error"], failed
    check_error(s.client.get(f"/v1/jobs/{job}/result"), 404)
    # the event stream of a failed job ends with it
    events = read_events(s, job)
    assert events and events[-1]["event"] == "job", events
    check_job(json.loads(events[-1]["data"]), state="failed", error=failed["error"])
    # not retried: still failed, still one attempt
    check_job(s.job(job), state="failed", attempts=1)


def test_inconsistent_frames_in_a_zip_fail(start_server, tiny):
    arr = tiny[2]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("f0.ply", ply_bytes(arr[0]))
        z.writestr("f1.ply", ply_bytes(arr[1][:-5]))  # fewer nodes than frame 0
        z.writestr("f2.ply", ply_bytes(arr[2]))
    s = start_server("--workers", "1")
    r = s.post(buf.getvalue(), "zip", eps=0.01)
    if r.status_code != 202:
        # seen before the job is made (422): the contract allows either
        check_error(r, 422)
        return
    check_job(s.wait(r.json()["id"]), state="failed", attempts=1)


def test_job_timeout(start_server, slow_scene):
    _, body = slow_scene
    s = start_server("--workers", "1", "--job-timeout", "1", *ROOMY)
    job = s.submit(body, "npy", eps=SLOW_EPS)["id"]
    failed = check_job(s.wait(job), state="failed", attempts=1)
    assert "--job-timeout" in failed["error"], failed
    check_error(s.client.get(f"/v1/jobs/{job}/result"), 404)
    wait_until(lambda: not descendants(s.pid), 30, "the timed-out encode to be ended")
    check_job(s.job(job), state="failed", attempts=1)


# ------------------------------------------------------------------------------------------
# GET /v1/jobs/{id}/result


def test_result_headers(done_job):
    s, job, crb = done_job
    r = s.client.get(f"/v1/jobs/{job['id']}/result")
    assert r.status_code == 200
    h = r.headers
    assert h["content-type"] == "application/octet-stream", h
    assert int(h["content-length"]) == len(r.content) == job["report"]["bytes"], h
    assert re.fullmatch(r'(W/)?"[^"]+"', h["etag"]), h
    assert h["accept-ranges"] == "bytes", h
    assert h.get("cache-control"), h
    assert h["access-control-allow-origin"] == "*", h
    exposed = {x.strip().lower() for x in h.get("access-control-expose-headers", "").split(",")}
    assert {"content-length", "content-range", "etag", "location"} <= exposed, h
    assert r.content == crb and crb.startswith(CRB_MAGIC)
    assert s.client.get(f"/v1/jobs/{job['id']}/result").headers["etag"] == h["etag"]


def test_result_verifies(done_job, medium, tmp_path):
    _, _, crb = done_job
    assert_verifies(crb, medium[0], 0.005, tmp_path)


def _range(s: Server, job_id: str, spec: str) -> httpx.Response:
    return s.client.get(f"/v1/jobs/{job_id}/result", headers={"Range": spec})


def test_result_ranges(done_job):
    s, job, full = done_job
    n = len(full)
    assert n > 300, n
    cases = {
        "bytes=0-99": (0, 99),
        "bytes=100-": (100, n - 1),
        "bytes=-50": (n - 50, n - 1),
        f"bytes={n - 10}-{n + 100}": (n - 10, n - 1),
        f"bytes={n - 1}-{n - 1}": (n - 1, n - 1),
    }
    for spec, (a, b) in cases.items():
        r = _range(s, job["id"], spec)
        assert r.status_code == 206, (spec, r.status_code, r.text[:200])
        assert r.headers["content-range"] == f"bytes {a}-{b}/{n}", (spec, r.headers)
        assert int(r.headers["content-length"]) == b - a + 1, (spec, r.headers)
        assert r.content == full[a : b + 1], spec
        assert r.headers["access-control-allow-origin"] == "*"

    step = n // 3 + 1
    parts = [_range(s, job["id"], f"bytes={a}-{min(a + step, n) - 1}") for a in range(0, n, step)]
    assert all(p.status_code == 206 for p in parts)
    assert b"".join(p.content for p in parts) == full


@pytest.mark.parametrize("spec", ["bytes={n}-", "bytes={n}-{m}", "bytes={m}-"])
def test_result_unsatisfiable_range_is_416(done_job, spec):
    s, job, full = done_job
    n = len(full)
    r = _range(s, job["id"], spec.format(n=n, m=n + 1000))
    assert r.status_code == 416, (r.status_code, r.headers)
    assert r.headers["access-control-allow-origin"] == "*"


def test_result_if_none_match(done_job):
    s, job, full = done_job
    url = f"/v1/jobs/{job['id']}/result"
    etag = s.client.get(url).headers["etag"]
    r = s.client.get(url, headers={"If-None-Match": etag})
    assert r.status_code == 304, r.status_code
    assert r.content == b""
    assert r.headers.get("etag") == etag
    r = s.client.get(url, headers={"If-None-Match": '"not-the-etag"'})
    assert r.status_code == 200 and r.content == full


def test_result_before_done_is_404(front, tiny):
    job = front.submit(tiny[1], "npy", eps=0.01)["id"]
    check_job(front.job(job), state="queued")
    check_error(front.client.get(f"/v1/jobs/{job}/result"), 404)


# ------------------------------------------------------------------------------------------
# GET /v1/jobs/{id}/events


def test_events_show_progress_until_done(start_server, slow_scene):
    _, body = slow_scene
    s = start_server("--workers", "1", *ROOMY)
    job = s.submit(body, "npy", eps=SLOW_EPS)["id"]
    events = read_events(s, job)
    assert events, "no events"
    assert all(e.get("event") == "job" for e in events), events
    jobs = [json.loads(e["data"]) for e in events]
    for j in jobs:
        check_job(j, id=job)
    states = [j["state"] for j in jobs]
    assert states[-1] == "done", states
    assert "failed" not in states and states.count("done") == 1, states
    running = [j for j in jobs if j["state"] == "running"]
    assert running, f"no running event before done: {states}"
    assert any(j["stage"] in STAGES - {"starting"} and is_num(j["percent"]) for j in running), running
    order = {"queued": 0, "running": 1, "done": 2}
    assert [order[x] for x in states] == sorted(order[x] for x in states), states


def test_events_of_a_finished_job(done_job):
    s, job, _ = done_job
    events = read_events(s, job["id"])
    assert len(events) == 1, events
    assert events[0]["event"] == "job"
    check_job(json.loads(events[0]["data"]), id=job["id"], state="done")


def test_events_end_when_the_job_is_deleted(start_server, tiny):
    s = start_server("--workers", "0")
    job = s.submit(tiny[1], "npy", eps=0.01)["id"]
    other = httpx.Client(base_url=s.url, timeout=30)

    def delete():
        assert other.delete(f"/v1/jobs/{job}").status_code == 204

    events = read_events(s, job, on_first=delete, timeout=60)
    other.close()
    assert events[0]["event"] == "job"
    check_job(json.loads(events[0]["data"]), id=job, state="queued")
    assert events[-1]["event"] == "deleted", events


# ------------------------------------------------------------------------------------------
# /metrics, /v1/health, /v1/openapi.json, CORS, the hosted page


SERIES = [
    'crb_jobs{state="queued"}',
    'crb_jobs{state="running"}',
    'crb_jobs{state="done"}',
    'crb_jobs{state="failed"}',
    "crb_queue_depth",
    'crb_encode_seconds_bucket{le="+Inf"}',
    "crb_encode_seconds_sum",
    "crb_encode_seconds_count",
    "crb_upload_bytes_total",
    "crb_result_bytes_total",
    "crb_served_bytes_total",
]


def test_metrics_count_jobs_and_bytes(start_server, tiny):
    _, body, arr = tiny
    s = start_server("--workers", "1")
    m0 = metrics(s)
    for name in SERIES:
        assert name in m0, f"{name} missing from /metrics: {sorted(m0)}"
    assert any(k.startswith("crb_encode_seconds_bucket{le=") and "+Inf" not in k for k in m0)

    job = s.submit(body, "npy", eps=0.01)["id"]
    check_job(s.wait(job), state="done")
    crb = s.result(job)
    bad = arr.copy()
    bad[0, 0, 0] = np.inf
    failed = s.submit(npy_bytes(bad), "npy", eps=0.01)["id"]
    check_job(s.wait(failed), state="failed")
    m1 = metrics(s)
    d = {k: m1[k] - m0.get(k, 0) for k in SERIES}
    assert d['crb_jobs{state="done"}'] == 1, d
    assert d['crb_jobs{state="failed"}'] == 1, d
    assert m1['crb_jobs{state="queued"}'] == 0 and m1['crb_jobs{state="running"}'] == 0, m1
    assert m1["crb_queue_depth"] == 0, m1
    assert d["crb_encode_seconds_count"] >= 1, d
    assert d["crb_encode_seconds_sum"] > 0, d
    assert m1['crb_encode_seconds_bucket{le="+Inf"}'] == m1["crb_encode_seconds_count"], m1
    assert d["crb_upload_bytes_total"] == len(body) + len(npy_bytes(bad)), d
    assert d["crb_result_bytes_total"] == len(crb), d
    assert d["crb_served_bytes_total"] >= len(crb), d
    buckets = sorted(
        (float(k.split('le="')[1].split('"')[0]), v)
        for k, v in m1.items() if k.startswith("crb_encode_seconds_bucket")
    )
    counts = [v for _, v in buckets]
    assert counts == sorted(counts), buckets  # cumulative


def test_metrics_queue_depth(start_server, tiny):
    s = start_server("--workers", "0")
    for _ in range(2):
        s.submit(tiny[1], "npy", eps=0.01)
    m = metrics(s)
    assert m["crb_queue_depth"] == 2 and m['crb_jobs{state="queued"}'] == 2, m


def test_health(front):
    r = front.client.get("/v1/health")
    assert r.status_code == 200
    assert r.headers["access-control-allow-origin"] == "*"
    h = r.json()
    assert h["status"] == "ok" and h["queue"] == "sqlite", h
    assert isinstance(h["version"], str) and h["version"], h


def test_openapi(front):
    r = front.client.get("/v1/openapi.json")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/json"), r.headers
    doc = r.json()
    assert str(doc.get("openapi", "")).startswith("3.1"), doc.get("openapi")
    assert doc["info"]["title"] and doc["info"]["version"], doc.get("info")
    paths = {re.sub(r"\{[^}]+\}", "{id}", p): ops for p, ops in doc["paths"].items()}
    want = {
        "/v1/jobs": {"get", "post"},
        "/v1/jobs/{id}": {"get", "delete"},
        "/v1/jobs/{id}/result": {"get"},
        "/v1/jobs/{id}/events": {"get"},
        "/v1/health": {"get"},
    }
    for p, methods in want.items():
        assert p in paths, f"{p} not in {sorted(doc['paths'])}"
        assert methods <= set(paths[p]), (p, sorted(paths[p]))
    post = paths["/v1/jobs"]["post"]
    assert {"202", "400", "413", "422", "503"} <= set(post["responses"]), post["responses"]


def test_cors_preflight(front):
    r = front.client.options(
        "/v1/jobs",
        headers={
            "Origin": "http://example.test",
            "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "authorization, content-type",
        },
    )
    assert r.status_code in (200, 204), (r.status_code, r.text)
    assert r.headers["access-control-allow-origin"] == "*"
    methods = r.headers.get("access-control-allow-methods", "").upper()
    assert "POST" in methods or methods == "*", r.headers
    allowed = r.headers.get("access-control-allow-headers", "").lower()
    assert "authorization" in allowed or allowed == "*", r.headers


def test_cors_on_every_answer(front, tiny):
    c = front.client
    answers = [
        c.get("/v1/health"),
        c.get("/metrics"),
        c.get("/v1/openapi.json"),
        c.get("/v1/jobs"),
        c.get("/v1/jobs/nothex"),
        c.post("/v1/jobs", params={"format": "npy"}, content=tiny[1]),
        c.post("/v1/jobs", params={"format": "npy", "eps": 0.01}, content=b"junk"),
        c.post("/v1/jobs", params={"format": "npy", "eps": 0.01}, content=tiny[1]),
    ]
    for r in answers:
        assert r.headers.get("access-control-allow-origin") == "*", (r.request.url, r.headers)
        exposed = r.headers.get("access-control-expose-headers", "").lower()
        for h in ("content-length", "content-range", "etag", "location"):
            assert h in exposed, (r.request.url, r.headers)


def test_hosted_page_built_in(front):
    r = front.client.get("/")
    assert r.status_code == 200, r.status_code
    assert r.headers["content-type"].startswith("text/html"), r.headers
    assert b"<" in r.content


def test_viewer_dir(start_server, tmp_path):
    d = tmp_path / "web-viewer"
    (d / "service").mkdir(parents=True)
    (d / "dist").mkdir()
    files = {
        "/": d / "service" / "index.html",
        "/app.js": d / "service" / "app.js",
        "/style.css": d / "service" / "style.css",
        "/player/crb-player.js": d / "dist" / "crb-player.js",
    }
    for url, f in files.items():
        f.write_bytes(f"/* test file for {url} {time.time_ns()} */\n".encode())
    s = start_server("--workers", "0", "--viewer-dir", d, "--token", "sekrit")
    for url, f in files.items():
        r = s.client.get(url)  # no token: the hosted page is open
        assert r.status_code == 200, (url, r.status_code)
        assert r.content == f.read_bytes(), url
    assert s.client.get("/nope.js").status_code == 404


# ------------------------------------------------------------------------------------------
# --token


def test_token(start_server, tiny, tmp_path):
    path, body, _ = tiny
    token = "t0k3n-for-tests"
    good = {"Authorization": f"Bearer {token}"}
    s = start_server("--workers", "1", "--token", token)
    job = s.submit(body, "npy", headers=good, eps=0.01)["id"]
    check_job(s.wait(job, headers=good), state="done")
    spare = s.submit(body, "npy", headers=good, eps=0.01)["id"]

    protected = [
        ("POST", "/v1/jobs?format=npy&eps=0.01", body, 202),
        ("GET", "/v1/jobs", None, 200),
        ("GET", f"/v1/jobs/{job}", None, 200),
        ("GET", f"/v1/jobs/{job}/events", None, 200),
        ("GET", f"/v1/jobs/{job}/result", None, 200),
        ("GET", "/v1/openapi.json", None, 200),
        ("GET", "/v1/jobs/0123456789abcdef0123456789abcdef", None, 404),
        ("DELETE", f"/v1/jobs/{spare}", None, 204),
    ]
    bad_headers = [
        {},
        {"Authorization": "Bearer wrong"},
        {"Authorization": f"Bearer {token}x"},
        {"Authorization": token},
        {"Authorization": f"Basic {token}"},
        {"Authorization": "Bearer"},
        {"Authorization": f"bearer{token}"},
    ]
    for method, url, content, _ in protected:
        for h in bad_headers:
            r = s.client.request(method, url, content=content, headers=h)
            check_error(r, 401)
    assert s.client.get("/v1/jobs", headers=good).json()["total"] == 2, "a 401 made a job"
    for method, url, content, want in protected:
        r = s.client.request(method, url, content=content, headers=good)
        assert r.status_code == want, (method, url, r.status_code, r.text[:200])
    assert_verifies(s.result(job, headers=good), path, 0.01, tmp_path)

    # open routes (the hosted page itself is test_hosted_page_built_in's and test_viewer_dir's)
    for url in ("/v1/health", "/metrics"):
        assert s.client.get(url).status_code == 200, url
    assert s.client.get("/").status_code != 401
    r = s.client.options(
        "/v1/jobs",
        headers={"Origin": "http://example.test", "Access-Control-Request-Method": "GET",
                 "Access-Control-Request-Headers": "authorization"},
    )
    # no token needed for a preflight (its exact status is test_cors_preflight's)
    assert r.status_code != 401 and r.status_code < 300, r.status_code
    assert r.headers.get("access-control-allow-origin") == "*", r.headers
