"""The shared table of bad encode options (tests/encode_request_cases.json, also read by the
command line's and the Python package's tests): POST /v1/jobs answers each with 400 and its
message, before it takes the upload, and creates no job."""

from __future__ import annotations

import json

import pytest

from conftest import REPO, Server

CASES = json.loads((REPO / "tests" / "encode_request_cases.json").read_text())["cases"]


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("front"), ["--workers", "0"])
    try:
        yield s
    finally:
        s.stop()


@pytest.mark.parametrize("case", CASES, ids=[c["id"] for c in CASES])
def test_bad_options_are_400_with_the_shared_message(front, case):
    before = front.client.get("/v1/jobs").json()["total"]
    r = front.post(b"not read", "npy", **case["options"])
    assert r.status_code == 400, r.text
    assert case["message"] in r.json()["error"], (case, r.json())
    assert front.client.get("/v1/jobs").json()["total"] == before


def test_an_unknown_option_is_400_naming_the_known_ones(front):
    r = front.post(b"not read", "npy", eps=0.01, blok_frames=4)
    assert r.status_code == 400, r.text
    assert r.json()["error"].startswith('unknown option "blok_frames"; the options are eps, eps_rel, '), r.json()
