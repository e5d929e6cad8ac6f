"""Embedded mode (SQLite queue in the data dir) survives a crash of the server; failing encodes
are retried a bounded number of times."""

from __future__ import annotations

import re

from conftest import (
    JOB_MEMORY,
    ROOMY,
    SLOW_EPS,
    assert_verifies,
    crb_files,
    descendants,
    pid_alive,
    wait_until,
)


def test_kill9_while_running_then_restart_finishes_the_job(
    start_server, slow_scene, tmp_path_factory, tmp_path
):
    path, body = slow_scene
    data = tmp_path_factory.mktemp("durable")
    s1 = start_server("--workers", "1", *ROOMY, data_dir=data)
    job = s1.submit(body, "npy", eps=SLOW_EPS)["id"]
    running = s1.wait(job, states=("running", "done", "failed"))
    assert running["state"] == "running" and running["attempts"] == 1, running
    # the encode runs in a child process: wait until it is there, so the kill is mid-encode
    kids = wait_until(lambda: descendants(s1.pid), 30, "the encode child process")
    s1.kill9()

    s2 = start_server("--workers", "1", *ROOMY, data_dir=data)
    done = s2.wait(job, timeout=180)
    assert done["state"] == "done", done
    assert done["attempts"] == 2, done
    assert done["error"] is None, done
    page = s2.client.get("/v1/jobs").json()
    assert page["total"] == 1 and page["jobs"][0]["id"] == job, page

    crb = s2.result(job)
    assert_verifies(crb, path, SLOW_EPS, tmp_path)
    # Whatever the first server's encode child did after its parent died, it must not leave a
    # second result: once it is gone, the store holds exactly one .crb, the one served.
    wait_until(lambda: not any(pid_alive(k) for k in kids), 120,
               f"the dead server's encode child {kids} to end")
    results = crb_files(s2.blobs)
    assert len(results) == 1, f"expected exactly one result, found {results}"
    assert results[0].read_bytes() == crb
    assert s2.job(job)["state"] == "done"


def test_kill9_while_queued_then_restart(start_server, tiny, tmp_path_factory, tmp_path):
    path, body, _ = tiny
    data = tmp_path_factory.mktemp("durable-queued")
    s1 = start_server("--workers", "0", data_dir=data)
    job = s1.submit(body, "npy", eps=0.01)["id"]
    s1.kill9()

    s2 = start_server("--workers", "1", data_dir=data)
    done = s2.wait(job)
    assert done["state"] == "done" and done["attempts"] == 1, done
    crb = s2.result(job)
    assert_verifies(crb, path, 0.01, tmp_path)
    etag = s2.client.get(f"/v1/jobs/{job}/result").headers["etag"]
    s2.kill9()

    # a finished job and its result outlive the server too
    s3 = start_server("--workers", "1", data_dir=data)
    again = s3.job(job)
    assert again["state"] == "done" and again["attempts"] == 1, again
    assert again["report"] == done["report"], (again, done)
    r = s3.client.get(f"/v1/jobs/{job}/result")
    assert r.status_code == 200 and r.content == crb
    assert r.headers["etag"] == etag
    assert len(crb_files(s3.blobs)) == 1


def test_out_of_memory_is_retried_then_fails_after_3_attempts(
    start_server, slow_scene, tiny, tmp_path
):
    s = start_server("--workers", "1", "--job-memory", JOB_MEMORY, *ROOMY)
    # the limit leaves enough for a small scene
    path, body, _ = tiny
    small = s.submit(body, "npy", eps=0.01)["id"]
    ok = s.wait(small)
    assert ok["state"] == "done", ok
    assert_verifies(s.result(small), path, 0.01, tmp_path)

    big = s.submit(slow_scene[1], "npy", eps=0.01)["id"]
    failed = s.wait(big, timeout=240)
    assert failed["state"] == "failed", failed
    assert failed["attempts"] == 3 and failed["max_attempts"] == 3, failed
    assert "after 3 attempts" in failed["error"], failed
    assert re.search(r"signal|memory", failed["error"], re.I), failed
    assert s.client.get(f"/v1/jobs/{big}/result").status_code == 404
    assert len(crb_files(s.blobs)) == 1  # the small job's only

    # the server itself is unharmed
    again = s.submit(body, "npy", eps=0.02)["id"]
    assert s.wait(again)["state"] == "done"


def test_max_attempts_2(start_server, slow_scene):
    s = start_server("--workers", "1", "--job-memory", JOB_MEMORY, "--max-attempts", "2", *ROOMY)
    job = s.submit(slow_scene[1], "npy", eps=0.01)
    assert job["max_attempts"] == 2, job
    failed = s.wait(job["id"], timeout=240)
    assert failed["state"] == "failed", failed
    assert failed["attempts"] == 2 and failed["max_attempts"] == 2, failed
    assert "after 2 attempts" in failed["error"], failed
