"""Scale-out: a PostgreSQL queue, a shared store, `crb serve --workers 0` fronts and
`crb worker`s; a worker that dies mid-job loses its lease and the job runs again elsewhere."""

from __future__ import annotations

from conftest import (
    JOB_MEMORY,
    ROOMY,
    SLOW_EPS,
    assert_verifies,
    blob_files,
    crb_files,
    descendants,
    pid_alive,
    wait_until,
)

EPSES = [SLOW_EPS * k for k in (1, 2, 3, 4)]  # four jobs with four different results


def test_worker_killed_mid_job(pg_url, start_server, start_worker, slow_scene,
                               tmp_path_factory, tmp_path):
    path, body = slow_scene
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", pg_url, "--store", str(store)]
    front = start_server(*queue, "--workers", "0", *ROOMY)
    health = front.client.get("/v1/health").json()
    assert health["status"] == "ok" and health["queue"] == "postgres", health

    w1 = start_worker(*queue, "--lease-secs", "3", "--workers", "1")
    w2 = start_worker(*queue, "--lease-secs", "3", "--workers", "1")
    for w in (w1, w2):
        assert w.match.group(1) == "1", w.lines
        assert "postgres" in w.match.group(2), w.lines

    ids = [front.submit(body, "npy", eps=eps)["id"] for eps in EPSES]
    # worker 1 is mid-job once it has an encode child
    kids = wait_until(lambda: descendants(w1.pid), 120, "worker 1 to start an encode")
    states = {j: front.job(j)["state"] for j in ids}
    assert "running" in states.values(), states
    w1.kill9()

    jobs = [front.wait(j, timeout=240) for j in ids]
    for j in jobs:
        assert j["state"] == "done", j
        assert j["error"] is None, j
    # the job worker 1 held was taken again once its lease ran out: two attempts; the others one
    assert sorted(j["attempts"] for j in jobs) == [1, 1, 1, 2], [
        (j["id"], j["attempts"]) for j in jobs
    ]
    assert w2.alive(), w2.stderr()

    results = {}
    for j, eps in zip(ids, EPSES):
        crb = front.result(j)
        assert_verifies(crb, path, eps, tmp_path)
        results[j] = crb
    assert len(set(results.values())) == 4

    # no job finished twice: once worker 1's orphaned encode (if any) has ended, the shared
    # store holds exactly the four results served
    wait_until(lambda: not any(pid_alive(k) for k in kids), 120,
               f"worker 1's encode child {kids} to end")
    on_disk = crb_files(store)
    assert sorted(p.read_bytes() for p in on_disk) == sorted(results.values()), on_disk
    for j in ids:
        assert front.job(j)["state"] == "done"

    # a second front on the same queue and store sees the same jobs and serves the same bytes
    front2 = start_server(*queue, "--workers", "0", *ROOMY)
    page = front2.client.get("/v1/jobs").json()
    assert page["total"] == 4, page
    assert {j["id"] for j in page["jobs"]} == set(ids), page
    assert [j["id"] for j in page["jobs"]] == ids[::-1], "not newest first"
    for j in page["jobs"]:
        assert j["state"] == "done", j
    for j in ids:
        assert front2.result(j) == results[j]
    assert front2.client.get("/v1/health").json()["queue"] == "postgres"


def test_front_and_worker_share_the_queue(pg_url, start_server, start_worker, tiny,
                                          tmp_path_factory, tmp_path):
    """A job posted to one front is run by a worker and its result is served by another
    front; a job deleted on one front is gone on the other."""
    path, body, _ = tiny
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", pg_url, "--store", str(store)]
    a = start_server(*queue, "--workers", "0")
    b = start_server(*queue, "--workers", "0")
    queued = a.submit(body, "npy", eps=0.01)["id"]
    assert b.job(queued)["state"] == "queued"
    r = b.client.delete(f"/v1/jobs/{queued}")
    assert r.status_code == 204, r.text
    assert a.client.get(f"/v1/jobs/{queued}").status_code == 404
    assert not blob_files(store), "the deleted job's upload is still in the store"

    start_worker(*queue, "--lease-secs", "3")
    job = a.submit(body, "npy", eps=0.01)["id"]
    done = b.wait(job)
    assert done["state"] == "done" and done["attempts"] == 1, done
    assert_verifies(b.result(job), path, 0.01, tmp_path)
    assert a.result(job) == b.result(job)


def test_worker_job_memory_and_max_attempts(pg_url, start_server, start_worker, slow_scene,
                                            tiny, tmp_path_factory, tmp_path):
    """`crb worker`'s own --job-memory applies to the jobs it runs; the attempts a job gets are
    the front's --max-attempts, recorded with the job when it is posted."""
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", pg_url, "--store", str(store)]
    front = start_server(*queue, "--workers", "0", "--max-attempts", "2", *ROOMY)
    start_worker(*queue, "--lease-secs", "3", "--job-memory", JOB_MEMORY)
    path, body, _ = tiny
    small = front.submit(body, "npy", eps=0.01)["id"]
    assert front.wait(small)["state"] == "done"
    assert_verifies(front.result(small), path, 0.01, tmp_path)
    job = front.submit(slow_scene[1], "npy", eps=0.01)["id"]
    failed = front.wait(job, timeout=240)
    assert failed["state"] == "failed", failed
    assert failed["attempts"] == 2 and failed["max_attempts"] == 2, failed
    assert "after 2 attempts" in failed["error"], failed


def test_worker_job_timeout(pg_url, start_server, start_worker, slow_scene, tmp_path_factory):
    store = tmp_path_factory.mktemp("store")
    queue = ["--queue", pg_url, "--store", str(store)]
    front = start_server(*queue, "--workers", "0", *ROOMY)
    w = start_worker(*queue, "--lease-secs", "3", "--job-timeout", "1")
    job = front.submit(slow_scene[1], "npy", eps=SLOW_EPS)["id"]
    failed = front.wait(job, timeout=120)
    assert failed["state"] == "failed", failed
    assert failed["attempts"] == 1, failed
    assert "--job-timeout" in failed["error"], failed
    wait_until(lambda: not descendants(w.pid), 30, "the timed-out encode to be ended")
