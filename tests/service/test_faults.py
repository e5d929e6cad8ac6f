"""The service under faults and strangers (issue 31): processes racing on a fresh database, a
database that goes away and comes back, idle sockets, early errors to a client still sending,
and requests that no well-behaved client makes. Each test is named after its fault and takes
seconds; the only timings asserted are "answered within N s" where the fault is about time."""

from __future__ import annotations

import io
import json
import os
import resource
import socket
import subprocess
import time
import urllib.error
import urllib.request
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from conftest import (
    CRB_BIN,
    ROOMY,
    SLOW_EPS,
    Postgres,
    descendants,
    ply_bytes,
    small_scene,
    wait_until,
)

# An answer that depends on nothing slow comes well within this, on a loaded machine too.
PROMPT_S = 2.0


def timed(call):
    """`call()` and the seconds it took."""
    t = time.monotonic()
    r = call()
    return r, time.monotonic() - t


def assert_json_error(r: httpx.Response, status: int) -> str:
    assert r.status_code == status, (r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith("application/json"), (r.headers, r.text[:300])
    body = r.json()
    assert set(body) == {"error"} and body["error"].strip(), body
    return body["error"]


# ------------------------------------------------------------------------------------------
# item 1: fronts and workers started together on a fresh PostgreSQL database


def test_fronts_and_workers_started_at_once_on_a_fresh_database_all_start(
        pg_url, start_server, start_worker, tmp_path_factory, tiny):
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", pg_url, "--store", str(store)]
    # Each constructor waits for its process's ready line: in threads, all start at once.
    with ThreadPoolExecutor(8) as pool:
        fronts = [pool.submit(start_server, *queue, "--workers", "0") for _ in range(4)]
        workers = [pool.submit(start_worker, *queue, "--workers", "1") for _ in range(4)]
        fronts = [f.result() for f in fronts]
        workers = [w.result() for w in workers]
    for p in fronts + workers:
        assert p.alive(), p.stderr()
    job = fronts[0].submit(tiny[1], "npy", eps=0.01)["id"]
    assert fronts[-1].wait(job)["state"] == "done"


# ------------------------------------------------------------------------------------------
# item 2: the database goes down and comes back


@pytest.fixture
def own_postgres():
    """A PostgreSQL server of the test's own, to crash and restart (durable: what was
    committed before the crash is there after it)."""
    pg = Postgres(durable=True)
    yield pg
    pg.stop()


def test_database_down_health_and_metrics_answer_at_once_and_recover(
        own_postgres, start_server, tmp_path_factory, tiny):
    url = own_postgres.new_database()
    store = tmp_path_factory.mktemp("store")
    s = start_server("--queue", url, "--store", str(store), "--workers", "0")
    job = s.submit(tiny[1], "npy", eps=0.01)["id"]
    assert "crb_database_up 1" in s.client.get("/metrics").text

    own_postgres.crash()
    # Health answers from the last probe: at once, and "down" within a probe or two.
    def down():
        r, took = timed(lambda: s.client.get("/v1/health"))
        assert took < PROMPT_S, f"/v1/health took {took:.2f} s"
        return r.status_code == 503 and r
    r = wait_until(down, 10, "health to report the database down", interval=0.1)
    assert r.json()["database"] == "down" and r.json()["status"] == "unavailable", r.json()

    for call in (
        lambda: s.client.get("/v1/jobs"),
        lambda: s.client.get(f"/v1/jobs/{job}"),
        lambda: s.post(tiny[1], "npy", eps=0.01),
    ):
        r, took = timed(call)
        assert took < PROMPT_S, f"{r.request.method} {r.request.url} took {took:.2f} s"
        assert "does not answer" in assert_json_error(r, 503)
        assert r.headers.get("retry-after"), r.headers
    r, took = timed(lambda: s.client.get("/metrics"))
    assert took < PROMPT_S, f"/metrics took {took:.2f} s"
    assert r.status_code == 200, r.text
    lines = r.text.splitlines()
    assert "crb_database_up 0" in lines, r.text
    # the job figures last read, not nothing
    assert 'crb_jobs{state="queued"} 1' in lines, r.text

    own_postgres.start()
    wait_until(lambda: s.client.get("/v1/health").status_code == 200, 15,
               "health to report the database up again", interval=0.1)
    assert s.client.get("/v1/health").json()["database"] == "up"
    assert s.job(job)["state"] == "queued"
    assert "crb_database_up 1" in s.client.get("/metrics").text.splitlines()


def test_database_outage_longer_than_the_lease_uses_no_attempt(
        own_postgres, start_server, start_worker, slow_scene, tmp_path_factory):
    url = own_postgres.new_database()
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", url, "--store", str(store)]
    front = start_server(*queue, "--workers", "0", *ROOMY)
    holder = start_worker(*queue, "--workers", "1", "--lease-secs", "2")
    job = front.submit(slow_scene[1], "npy", eps=SLOW_EPS)["id"]
    wait_until(lambda: descendants(holder.pid), 60, "the worker to start its encode")
    # a second worker, which would take the job once its lease has run out
    start_worker(*queue, "--workers", "1", "--lease-secs", "2")
    own_postgres.crash()
    time.sleep(3)  # longer than the lease
    own_postgres.start()
    wait_until(lambda: front.client.get("/v1/health").status_code == 200, 15,
               "the front to see the database again", interval=0.1)
    done = front.wait(job, timeout=240)
    assert done["state"] == "done" and done["attempts"] == 1, done
    assert done["error"] is None, done


# ------------------------------------------------------------------------------------------
# item 7: an ε beyond float32, and zips whose entries climb out


def test_eps_beyond_float32_is_refused_at_the_door(start_server, tiny, tmp_path):
    s = start_server("--workers", "1")
    message = assert_json_error(s.post(tiny[1], "npy", eps=1e308), 400)
    assert "too large" in message and "3.4028" in message, message
    # eps_rel is relative to the scene: the encoder refuses it, with the same message.
    job = s.submit(tiny[1], "npy", eps_rel=1e300)["id"]
    failed = s.wait(job)
    assert failed["state"] == "failed" and "too large" in failed["error"], failed
    assert "internal" not in failed["error"], failed
    # the command line, with the same message
    src = tmp_path / "tiny.npy"
    src.write_bytes(tiny[1])
    p = subprocess.run([CRB_BIN, "encode", str(src), "-o", str(tmp_path / "x.crb"),
                        "--eps", "1e308", "--backend", "cpu"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and "too large" in p.stderr and "internal" not in p.stderr, p.stderr


@pytest.mark.parametrize("evil", ["../f9.ply", "frames/../../f9.ply", "/tmp/f9.ply",
                                  "frames\\f9.ply"])
def test_zip_with_an_entry_that_climbs_out_is_refused_naming_it(start_server, evil):
    arr = small_scene(frames=3)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("f0.ply", ply_bytes(arr[0]))
        z.writestr("f1.ply", ply_bytes(arr[1]))
        # zipfile rewrites some names on write: set the raw name
        info = zipfile.ZipInfo("placeholder.ply")
        info.filename = evil
        z.writestr(info, ply_bytes(arr[2]))
    s = start_server("--workers", "0")
    message = assert_json_error(s.post(buf.getvalue(), "zip", eps=0.01), 422)
    assert json.dumps(evil) in message, message


# ------------------------------------------------------------------------------------------
# item 8: one error shape


def test_strange_paths_and_methods_get_json_errors(start_server):
    s = start_server("--workers", "0")
    assert_json_error(s.client.get("/v1/jobs/%FF"), 400)
    long_id = "a" * 60_000
    message = assert_json_error(s.client.get(f"/v1/jobs/{long_id}"), 404)
    assert len(message) < 200 and message.endswith('…"'), message
    assert_json_error(s.client.put("/v1/jobs"), 405)
    assert_json_error(s.client.get("/v1/nothing"), 404)
    assert_json_error(s.client.get("/no-such-page.js"), 404)


def raw_answer(port: int, request: bytes) -> tuple[str, bytes]:
    """The head and body of the answer to `request`, sent as is."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as c:
        c.sendall(request)
        data = b""
        while chunk := c.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return head.decode("latin-1"), body


@pytest.mark.parametrize("lengths", [["-1"], ["99999999999999999999999"], ["1", "2"]])
def test_negative_overflowing_or_repeated_content_length_gets_a_json_400(start_server, lengths):
    s = start_server("--workers", "0")
    fields = "".join(f"Content-Length: {n}\r\n" for n in lengths)
    head, body = raw_answer(s.port, f"POST /v1/jobs?format=npy&eps=0.01 HTTP/1.1\r\nHost: x\r\n"
                                    f"{fields}\r\nxx".encode())
    assert head.startswith("HTTP/1.1 400 "), head
    assert "content-type: application/json" in head.lower(), head
    assert "Content-Length" in json.loads(body)["error"], body


def test_bearer_scheme_is_case_insensitive(start_server):
    s = start_server("--workers", "0", "--token", "sekrit")
    for value in ("Bearer sekrit", "bearer sekrit", "BEARER  sekrit"):
        r = s.client.get("/v1/jobs", headers={"Authorization": value})
        assert r.status_code == 200, (value, r.status_code, r.text)
    assert_json_error(s.client.get("/v1/jobs", headers={"Authorization": "bearer wrong"}), 401)


# ------------------------------------------------------------------------------------------
# item 5: idle connections that never finish their headers


def open_idle(port: int, n: int) -> list[socket.socket]:
    """`n` connections that each send half a request head and then nothing."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < n + 200:
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, n + 200), hard))
    socks = []
    for _ in range(n):
        c = socket.create_connection(("127.0.0.1", port))
        c.sendall(b"GET /v1/health HTTP/1.1\r\nHost: x\r\n")
        socks.append(c)
    return socks


def closed_by_server(c: socket.socket) -> bool:
    c.settimeout(0)
    try:
        return c.recv(1) == b""
    except BlockingIOError:
        return False
    except OSError:  # reset
        return True


def test_thousands_of_idle_connections_health_answers_and_they_are_closed(start_server):
    s = start_server("--workers", "0", "--header-timeout", "2")
    socks = open_idle(s.port, 3000)
    try:
        r, took = timed(lambda: httpx.get(f"{s.url}/v1/health", timeout=10))
        assert r.status_code == 200 and took < PROMPT_S, (r.status_code, took)
        wait_until(lambda: all(closed_by_server(c) for c in socks), 20,
                   "the idle connections to be closed after --header-timeout")
    finally:
        for c in socks:
            c.close()


def server_sockets(pid: int) -> int:
    n = 0
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            n += fd.readlink().name.startswith("socket:")
        except OSError:
            pass
    return n


def test_connections_beyond_max_connections_wait_and_are_not_opened(start_server):
    s = start_server("--workers", "0", "--max-connections", "50", "--header-timeout", "3")
    socks = open_idle(s.port, 400)
    try:
        # the listener and the database's connections are sockets too: a few dozen at most
        time.sleep(0.5)
        assert server_sockets(s.pid) <= 50 + 20, server_sockets(s.pid)
    finally:
        for c in socks:
            c.close()
    r = httpx.get(f"{s.url}/v1/health", timeout=30)
    assert r.status_code == 200


# ------------------------------------------------------------------------------------------
# item 4: an early error to a client that is still sending


def urllib_post(url: str, body: bytes) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=body, method="POST",
                                 headers={"Content-Type": "application/octet-stream"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def test_urllib_over_size_upload_reads_the_413_not_a_broken_pipe(start_server):
    s = start_server("--workers", "0", "--max-upload", "1000")
    # more than the socket buffers hold: the server must read it to let the client finish
    status, body = urllib_post(f"{s.url}/v1/jobs?format=npy&eps=0.01", b"\0" * (40 << 20))
    assert status == 413 and "--max-upload" in body["error"], (status, body)


def test_urllib_upload_to_a_full_queue_reads_the_503(start_server):
    s = start_server("--workers", "0", "--max-queued", "0")
    status, body = urllib_post(f"{s.url}/v1/jobs?format=npy&eps=0.01", b"\0" * (40 << 20))
    assert status == 503 and "full" in body["error"], (status, body)


# ------------------------------------------------------------------------------------------
# item 6: temporaries that stopped fronts and workers leave in a shared store


def test_partials_left_by_killed_processes_are_swept_and_live_ones_stay(
        pg_url, start_server, start_worker, tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    (store / "uploads").mkdir()
    (store / "results").mkdir()
    old = time.time() - 3600

    def leftover(path: Path) -> Path:
        path.write_bytes(b"half an upload")
        os.utime(path, (old, old))
        return path

    before = leftover(store / "uploads" / ".partial-killed-front.npy")
    fresh = store / "results" / ".partial-live-encode.crb"
    fresh.write_bytes(b"")
    queue = ["--queue", pg_url, "--store", str(store), "--lease-secs", "1"]
    start_server(*queue, "--workers", "0")
    start_worker(*queue, "--workers", "1")
    wait_until(lambda: not before.exists(), 10, "the sweep at start")
    # and later ones, at the next sweep (every lease)
    later = leftover(store / "results" / "..partial-killed-encode.crb.x.tmp")
    wait_until(lambda: not later.exists(), 10, "a periodic sweep")
    assert fresh.exists(), "a temporary written to recently is swept"


# ------------------------------------------------------------------------------------------
# item 9: a binary built without web-viewer/dist


def test_page_without_the_player_loads_it_lazily_and_says_how_to_get_it(start_server):
    s = start_server("--workers", "0")
    app = s.client.get("/app.js")
    assert app.status_code == 200
    # a static import of a missing module would stop the whole page
    assert not any(line.startswith("import ") for line in app.text.splitlines()), app.text[:500]
    assert "import( '/player/crb-player.js' )" in app.text and "npm run build" in app.text
    player = s.client.get("/player/crb-player.js")
    if player.status_code != 200:  # this binary was built without it
        assert_json_error(player, 404)
