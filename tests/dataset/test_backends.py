"""Backends: every item comes back once with its result or its error, on each backend; a
dataset generated on Ray equals the process-pool one (where the `ray` extra is installed)."""

from __future__ import annotations

import io
import json

import pytest

from dataset.backends import run_all
from dataset.generate import generate
from scenarios.route_file import read_routes
from tests.dataset.gen_helpers import LIMIT, TINY


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three is bad")
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_and_errors_come_back_once(workers):
    out = {item: (res, err) for item, res, err in
           run_all(_square_or_fail, range(6), workers, "process")}
    assert sorted(out) == list(range(6))
    assert all(out[i] == (i * i, None) for i in (0, 1, 2, 4, 5))
    assert out[3][0] is None and "ValueError: three is bad" in out[3][1]


def test_bad_backend_or_workers():
    with pytest.raises(ValueError, match="unknown backend 'spark'"):
        run_all(_square_or_fail, [1], 1, "spark")
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_all(_square_or_fail, [1], 0, "process")


def test_ray_backend_gives_the_same_dataset(tiny, routes_xml, tmp_path):
    ray = pytest.importorskip("ray", reason="the optional extra `ray` is not installed")
    out, _ = tiny
    try:
        summary = generate(read_routes(routes_xml), routes_xml.stem, tmp_path / "ray", TINY,
                           workers=2, backend="ray", limit=LIMIT, stream=io.StringIO())
    finally:
        ray.shutdown()
    assert summary["status"] == "complete"
    a = json.loads((out / "meta/manifest.json").read_text())
    b = json.loads((tmp_path / "ray/meta/manifest.json").read_text())
    assert a == b
