"""Fixtures and helpers for the black-box tests of `crb serve` / `crb worker` (issue 9).

Every test talks to the real binary (``$CRB_BIN``, default ``target/release/crb``) over HTTP on
the loopback interface. Servers and workers are started in a session (process group) of their
own, so that teardown can end them together with any encode child they left behind.
"""

from __future__ import annotations

import contextlib
import glob
import io
import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
CRB_BIN = os.environ.get("CRB_BIN", str(REPO / "target" / "release" / "crb"))
DATASETS = Path(os.environ.get("CRB_DATASETS", REPO.parent / "shared" / "datasets"))
if not DATASETS.is_dir():
    # The steering repository's shared/ folder sits beside the project checkout (…/shared).
    for cand in (REPO / "shared" / "datasets", Path("/work/shared/datasets")):
        if cand.is_dir():
            DATASETS = cand
            break

CRB_MAGIC = b"\x89CRB\r\n\x1a\n"
LISTEN_RE = re.compile(r"^crb serve: listening on http://127\.0\.0\.1:(\d+)\s*$")
WORKER_RE = re.compile(r"^crb worker: started \((\d+) workers?\) on (.+?)\s*$")
TERMINAL = ("done", "failed")
STAGES = {
    "starting",  # taken, before the encode process first reports
    "reading",
    "srb_construction",
    "srb_combination",
    "un_compression_1",
    "crb_construction",
    "un_compression_2",
    "entropy_coding",
    "verification",
    "writing",
}
HTTP_TIMEOUT = httpx.Timeout(60.0)


# ------------------------------------------------------------------------------------------
# processes


def descendants(pid: int) -> list[int]:
    """Every live descendant of `pid` (children, grandchildren, ...), from /proc."""
    children: dict[int, list[int]] = {}
    for stat in glob.glob("/proc/[0-9]*/stat"):
        try:
            text = Path(stat).read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...; comm may hold spaces and parentheses.
        rest = text[text.rfind(")") + 2 :].split()
        if len(rest) < 2 or rest[0] == "Z":
            continue
        children.setdefault(int(rest[1]), []).append(int(text.split(" ", 1)[0]))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def pid_alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return state[state.rfind(")") + 2 :].split()[0] != "Z"


ALL_PROCS: list["Proc"] = []


class Proc:
    """A `crb serve` or `crb worker` process whose stderr is collected by a thread."""

    def __init__(self, args: list[str], ready_re: re.Pattern, what: str, env=None):
        self.args = args
        self.what = what
        self.lines: list[str] = []
        self._ready = threading.Event()
        self.match: re.Match | None = None
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
            env=env,
        )
        self.pid = self.proc.pid
        self.pgid = self.proc.pid
        ALL_PROCS.append(self)
        self._ready_re = ready_re
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        if not self._ready.wait(30):
            self.stop()
            raise AssertionError(f"{what} did not print its ready line in 30 s: {self.stderr()}")
        if self.match is None:
            self.stop()
            raise AssertionError(
                f"{what} exited ({self.proc.returncode}) before its ready line: {self.stderr()}"
            )

    def _read(self):
        assert self.proc.stderr is not None
        for raw in self.proc.stderr:
            line = raw.decode("utf-8", "replace").rstrip("\n")
            self.lines.append(line)
            if self.match is None:
                m = self._ready_re.match(line)
                if m:
                    self.match = m
                    self._ready.set()
        self._ready.set()

    def stderr(self) -> str:
        return "\n".join(self.lines[-60:])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill9(self):
        """SIGKILL the process itself (not its children), as a crash would."""
        if self.alive():
            os.kill(self.pid, signal.SIGKILL)
        self.proc.wait(10)

    def kill_group(self):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pgid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(10)

    def stop(self):
        """SIGTERM, then SIGKILL after 10 s; then SIGKILL whatever is left of its group."""
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.kill_group()
        self._thread.join(10)
        if self.proc.stderr is not None and not self._thread.is_alive():
            self.proc.stderr.close()


class Server(Proc):
    def __init__(self, data_dir: Path, flags: list[str], env=None):
        self.data_dir = Path(data_dir)
        args = [CRB_BIN, "serve", "--addr", "127.0.0.1:0", "--data-dir", str(data_dir), *flags]
        super().__init__(args, LISTEN_RE, "crb serve", env=env)
        assert self.match is not None
        self.port = int(self.match.group(1))
        self.url = f"http://127.0.0.1:{self.port}"
        self.client = httpx.Client(base_url=self.url, timeout=HTTP_TIMEOUT)
        self.flags = flags

    @property
    def blobs(self) -> Path:
        return self.data_dir / "blobs"

    def stop(self):
        if hasattr(self, "client"):
            self.client.close()
        super().stop()

    def kill9(self):
        self.client.close()
        super().kill9()

    # -- API helpers ---------------------------------------------------------------------
    def post(self, body: bytes, fmt: str = "npy", headers=None, **params) -> httpx.Response:
        params = {"format": fmt, **params}
        return self.client.post("/v1/jobs", params=params, content=body, headers=headers)

    def submit(self, body: bytes, fmt: str = "npy", headers=None, **params) -> dict:
        r = self.post(body, fmt, headers=headers, **params)
        assert r.status_code == 202, f"POST /v1/jobs -> {r.status_code} {r.text[:300]}"
        return r.json()

    def job(self, job_id: str, headers=None) -> dict:
        r = self.client.get(f"/v1/jobs/{job_id}", headers=headers)
        assert r.status_code == 200, f"GET /v1/jobs/{job_id} -> {r.status_code} {r.text[:300]}"
        return r.json()

    def wait(self, job_id: str, states=TERMINAL, timeout: float = 120, headers=None) -> dict:
        return wait_job(self.client, job_id, states, timeout, headers)

    def result(self, job_id: str, headers=None) -> bytes:
        r = self.client.get(f"/v1/jobs/{job_id}/result", headers=headers)
        assert r.status_code == 200, f"GET result -> {r.status_code} {r.text[:300]}"
        return r.content


class Worker(Proc):
    def __init__(self, flags: list[str]):
        super().__init__([CRB_BIN, "worker", *flags], WORKER_RE, "crb worker")


def wait_job(client: httpx.Client, job_id: str, states=TERMINAL, timeout=120.0, headers=None):
    """Polls GET /v1/jobs/{id} until its state is one of `states` (a hang guard, not a timing
    assertion)."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        r = client.get(f"/v1/jobs/{job_id}", headers=headers)
        assert r.status_code == 200, f"GET /v1/jobs/{job_id} -> {r.status_code} {r.text[:300]}"
        last = r.json()
        if last["state"] in states:
            return last
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} not in {states} after {timeout} s: {last}")


def wait_until(pred, timeout=30.0, what="condition", interval=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="session", autouse=True)
def _no_process_outlives_the_session():
    yield
    for p in ALL_PROCS:
        p.kill_group()


@pytest.fixture
def start_server(tmp_path_factory):
    """start_server(*flags, data_dir=None, env=None) -> Server; all are stopped at teardown."""
    started: list[Server] = []

    def start(*flags: str, data_dir: Path | None = None, env=None) -> Server:
        d = data_dir or tmp_path_factory.mktemp("data")
        s = Server(Path(d), [str(f) for f in flags], env=env)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture
def start_worker():
    started: list[Worker] = []

    def start(*flags: str) -> Worker:
        w = Worker([str(f) for f in flags])
        started.append(w)
        return w

    yield start
    for w in started:
        w.stop()


# ------------------------------------------------------------------------------------------
# scenes


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def pc2_bytes(arr: np.ndarray, start: float = 0.0, rate: float = 1.0) -> bytes:
    frames, nodes, _ = arr.shape
    header = b"POINTCACHE2\0" + struct.pack("<iiffi", 1, nodes, start, rate, frames)
    return header + np.ascontiguousarray(arr, dtype="<f4").tobytes()


def ply_bytes(frame: np.ndarray, ascii_: bool = False) -> bytes:
    n = len(frame)
    fmt = "ascii" if ascii_ else "binary_little_endian"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment crb service test\nelement vertex {n}\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    ).encode()
    f32 = np.ascontiguousarray(frame, dtype="<f4")
    if not ascii_:
        return header + f32.tobytes()
    # repr of a float32 widened to float64 parses back to the same float32.
    rows = "".join(
        f"{float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in f32.astype(np.float64)
    )
    return header + rows.encode()


def obj_bytes(frame: np.ndarray) -> bytes:
    rows = "".join(
        f"v {float(x)!r} {float(y)!r} {float(z)!r}\n"
        for x, y, z in np.asarray(frame, dtype=np.float32).astype(np.float64)
    )
    return ("# crb service test\n" + rows).encode()


def obj_zip_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for i in reversed(range(len(arr))):
            z.writestr(f"frames/f{i:03d}.obj", obj_bytes(arr[i]))
    return buf.getvalue()


def ply_zip_bytes(arr: np.ndarray, ascii_: bool = False, prefix: str = "frame_") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        # Written out of order on purpose: the server sorts by name.
        for i in reversed(range(len(arr))):
            z.writestr(f"{prefix}{i:04d}.ply", ply_bytes(arr[i], ascii_))
    return buf.getvalue()


def _dataset(name: str) -> np.ndarray:
    path = DATASETS / name / "positions.npy"
    if not path.is_file():
        pytest.fail(f"dataset {path} missing (set CRB_DATASETS to the datasets folder)")
    return np.load(path, mmap_mode="r")


def small_scene(frames: int = 4, nodes: int = 200) -> np.ndarray:
    """A few frames of real particles (sph_dragon, during the splash), float32."""
    p = _dataset("sph_dragon")
    return np.ascontiguousarray(p[40 : 40 + frames, :nodes], dtype=np.float32)


@pytest.fixture(scope="session")
def slow_scene(tmp_path_factory) -> tuple[Path, bytes]:
    """The whole sph_dragon scene (81 frames x 46,076 particles, 45 MB): encoding it at
    SLOW_EPS takes a few seconds on two cores, and its encode needs more address space than
    JOB_MEMORY."""
    arr = np.ascontiguousarray(_dataset("sph_dragon"), dtype=np.float32)
    path = tmp_path_factory.mktemp("slow") / "dragon.npy"
    np.save(path, arr)
    return path, path.read_bytes()


SLOW_EPS = 0.0001
# A --job-memory limit (address space) that the tiny scene's encode fits in and the slow
# scene's does not: they need under 96 and over 256 MiB with `crb encode --backend cpu`.
JOB_MEMORY = str(128 * 2**20)
# Flags for servers that take the slow scene: limits well above it, whatever the defaults are.
ROOMY = ["--max-upload", "1000000000", "--max-node-frames", "1000000000"]


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> tuple[Path, bytes, np.ndarray]:
    arr = small_scene()
    path = tmp_path_factory.mktemp("tiny") / "tiny.npy"
    np.save(path, arr)
    return path, path.read_bytes(), arr


# ------------------------------------------------------------------------------------------
# verification


def crb_verify(crb: bytes | Path, original: Path, tmp: Path) -> dict:
    if isinstance(crb, bytes):
        path = tmp / f"result-{time.monotonic_ns()}.crb"
        path.write_bytes(crb)
    else:
        path = crb
    p = subprocess.run(
        [CRB_BIN, "verify", str(path), str(original), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, f"crb verify exited {p.returncode}: {p.stdout}{p.stderr}"
    return json.loads(p.stdout)


def assert_verifies(crb: bytes, original: Path, eps: float, tmp: Path) -> dict:
    assert crb.startswith(CRB_MAGIC), f"result is not a .crb: {crb[:16]!r}"
    v = crb_verify(crb, original, tmp)
    assert v["within_bound"] is True, v
    assert v["non_finite"] == 0, v
    assert v["max_error"] <= eps, v
    return v


def blob_files(root: Path) -> list[Path]:
    return sorted(p for p in Path(root).rglob("*") if p.is_file())


def crb_files(root: Path) -> list[Path]:
    out = []
    for p in blob_files(root):
        with contextlib.suppress(OSError), open(p, "rb") as f:
            if f.read(len(CRB_MAGIC)) == CRB_MAGIC:
                out.append(p)
    return out


# ------------------------------------------------------------------------------------------
# PostgreSQL


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Postgres:
    def __init__(self, durable: bool = False):
        """`durable`: commits reach the disk, so that they survive `crash` (slower)."""
        self.durable = durable
        bins = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
        if not bins:
            pytest.fail("no /usr/lib/postgresql/*/bin/initdb (scripts/test-service.sh installs it)")
        self.bin = Path(bins[-1]).parent
        self.root = Path(tempfile.mkdtemp(prefix="crb-pg-"))
        self.data = self.root / "data"
        self.sock = self.root / "sock"
        self.sock.mkdir()
        self.port = free_port()
        self.as_root = os.geteuid() == 0
        if self.as_root:
            shutil.chown(self.root, "postgres", "postgres")
            shutil.chown(self.sock, "postgres", "postgres")
        self._run("initdb", "-D", str(self.data), "-U", "postgres", "-A", "trust", "--no-sync",
                  "-E", "UTF8")
        self.start()
        self.n = 0

    def start(self):
        """Starts the server (again, after `crash`) on the same port and data."""
        opts = f"-p {self.port} -k {self.sock} -c listen_addresses=127.0.0.1 -c max_connections=200"
        if not self.durable:
            opts += " -c fsync=off -c synchronous_commit=off -c full_page_writes=off"
        self._run("pg_ctl", "-D", str(self.data), "-l", str(self.root / "log"), "-o", opts,
                  "-w", "-t", "60", "start")

    def crash(self):
        """Stops the server at once, as a crash or a lost network would (`-m immediate`)."""
        self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")

    def _run(self, tool: str, *args: str):
        cmd = [str(self.bin / tool), *args]
        if self.as_root:
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=self.root)
        if p.returncode != 0:
            log = (self.root / "log").read_text() if (self.root / "log").exists() else ""
            raise AssertionError(f"{tool} failed ({p.returncode}): {p.stdout}{p.stderr}{log}")
        return p.stdout

    def new_database(self) -> str:
        self.n += 1
        name = f"crb_test_{self.n}"
        self._run("createdb", "-h", "127.0.0.1", "-p", str(self.port), "-U", "postgres", name)
        return f"postgres://postgres@127.0.0.1:{self.port}/{name}"

    def stop(self):
        with contextlib.suppress(Exception):
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres():
    pg = Postgres()
    yield pg
    pg.stop()


@pytest.fixture
def pg_url(postgres) -> str:
    """A fresh database on the session's PostgreSQL server."""
    return postgres.new_database()
