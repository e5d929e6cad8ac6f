"""Property-based conformance of the live server to its own /v1/openapi.json (schemathesis):
no 5xx for any generated request, every status code documented, every body matching its
schema. The server runs no jobs (--workers 0) and takes small uploads only, so the random
POSTs stay cheap. At most 50 examples per operation."""

from __future__ import annotations

import re

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    response_schema_conformance,
    status_code_conformance,
)

from conftest import Server

CHECKS = [not_a_server_error, status_code_conformance, response_schema_conformance]
CONTRACT = [
    ("GET", "/v1/jobs"),
    ("POST", "/v1/jobs"),
    ("GET", "/v1/jobs/{id}"),
    ("DELETE", "/v1/jobs/{id}"),
    ("GET", "/v1/jobs/{id}/result"),
    ("GET", "/v1/jobs/{id}/events"),
    ("GET", "/v1/health"),
]


def norm(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "{id}", path)


@pytest.fixture(scope="module")
def st_server(tmp_path_factory):
    s = Server(
        tmp_path_factory.mktemp("schemathesis"),
        ["--workers", "0", "--max-upload", "65536", "--max-queued", "10000"],
    )
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture(scope="module")
def operations(st_server):
    schema = schemathesis.openapi.from_url(f"{st_server.url}/v1/openapi.json")
    ops = {}
    for result in schema.get_all_operations():
        op = result.ok()
        ops[(op.method.upper(), norm(op.path))] = op
    return ops


def fuzz(op, base_url: str):
    @given(case=op.as_strategy())
    @settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck),
              derandomize=True, database=None)
    def run(case):
        case.call_and_validate(base_url=base_url, checks=CHECKS, timeout=30)

    run()


@pytest.mark.parametrize("method,path", CONTRACT, ids=[f"{m} {p}" for m, p in CONTRACT])
def test_operation_conforms(operations, st_server, method, path):
    assert (method, path) in operations, f"{method} {path} not in the document: {sorted(operations)}"
    fuzz(operations[(method, path)], st_server.url)


def test_other_documented_operations_conform(operations, st_server):
    for key, op in sorted(operations.items()):
        if key not in CONTRACT:
            fuzz(op, st_server.url)
