"""The s3:// store: `crb serve --store s3://bucket/prefix` against an S3-compatible server on
loopback (moto's, started here), through the `object_store` crate's real S3 client."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from conftest import assert_verifies, free_port, wait_until

BUCKET = "crb-test"


@pytest.fixture(scope="module")
def s3():
    port = free_port()
    moto = Path(sys.executable).parent / "moto_server"
    proc = subprocess.Popen([str(moto), "-H", "127.0.0.1", "-p", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        def up():
            try:
                return httpx.get(url, timeout=1).status_code < 500
            except httpx.HTTPError:
                return False
        wait_until(up, 30, "moto_server to answer")
        assert httpx.put(f"{url}/{BUCKET}").status_code == 200
        yield url
    finally:
        proc.kill()
        proc.wait()


def keys(s3_url: str) -> list[str]:
    listing = httpx.get(f"{s3_url}/{BUCKET}", params={"list-type": "2"}).text
    return sorted(re.findall(r"<Key>([^<]+)</Key>", listing))


def s3_env(s3_url: str) -> dict:
    return {
        **os.environ,
        "AWS_ENDPOINT": s3_url,
        "AWS_ALLOW_HTTP": "true",
        "AWS_ACCESS_KEY_ID": "test",
        "AWS_SECRET_ACCESS_KEY": "test",
        "AWS_REGION": "us-east-1",
    }


def test_jobs_store_their_upload_and_result_in_s3(s3, start_server, tiny, tmp_path):
    s = start_server("--store", f"s3://{BUCKET}/jobs", env=s3_env(s3))
    path, body, _ = tiny
    job = s.submit(body, "npy", eps=0.01)["id"]
    assert f"jobs/uploads/{job}" in keys(s3), "the upload is in the bucket before 202"
    done = s.wait(job)
    assert done["state"] == "done", done
    assert f"jobs/results/{job}-1.crb" in keys(s3)
    crb = s.result(job)
    assert_verifies(crb, path, 0.01, tmp_path)
    part = s.client.get(f"/v1/jobs/{job}/result", headers={"Range": "bytes=5-20"})
    assert part.status_code == 206 and part.content == crb[5:21]
    # nothing of the job is kept on the server's own disk
    blobs = s.data_dir / "blobs"
    assert not blobs.exists() or not any(p.is_file() for p in blobs.rglob("*"))
    assert s.client.delete(f"/v1/jobs/{job}").status_code == 204
    assert not [k for k in keys(s3) if job in k], keys(s3)


def test_an_unreachable_bucket_fails_the_job_not_the_server(s3, start_server, tiny):
    env = s3_env(s3)
    s = start_server("--store", "s3://no-such-bucket", env=env)
    r = s.post(tiny[1], "npy", eps=0.01)
    assert r.status_code == 503, r.text
    assert "cannot upload" in r.json()["error"], r.json()
    assert s.client.get("/v1/health").status_code == 200
