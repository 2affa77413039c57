"""Backends: every item comes back once with its result or its error, on each backend; a
dataset generated on Ray equals the process-pool one (where the `ray` extra is installed)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import pytest

from dataset.backends import Affinity, run_all
from dataset.generate import generate
from scenarios.route_file import read_routes
from tests.dataset.gen_helpers import LIMIT, TINY


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three is bad")
    return x * x


@pytest.mark.parametrize(("workers", "group"), [(1, None), (2, None), (2, lambda x: x % 2)])
def test_results_and_errors_come_back_once(workers, group):
    out = {item: (res, err) for item, res, err in
           run_all(_square_or_fail, range(6), workers, "process", group=group)}
    assert sorted(out) == list(range(6))
    assert all(out[i] == (i * i, None) for i in (0, 1, 2, 4, 5))
    assert out[3][0] is None and "ValueError: three is bad" in out[3][1]


def test_affinity_keeps_a_group_on_its_workers():
    """Two workers over towns a (3 jobs), b (2), c (2): each starts a town of its own, stays
    on it, then takes a town nobody has run, then helps with what is left."""
    plan = Affinity(["a1", "a2", "b1", "a3", "b2", "c1", "c2"], group=lambda j: j[0])
    assert [plan.take(None), plan.take(None)] == [("a", "a1"), ("b", "b1")]
    order = []
    for worker, ran in ((1, "a"), (2, "b"), (2, "b"), (1, "a"), (1, "a")):
        plan.done(worker, ran)
        order.append((worker, plan.take(worker)[1]))
    assert order == [(1, "a2"), (2, "b2"), (2, "c1"), (1, "a3"), (1, "c2")]
    assert not plan and plan.pending() == []


def test_affinity_without_groups_keeps_item_order():
    plan = Affinity(range(4))
    assert [plan.take(None)[1] for _ in range(2)] == [0, 1]
    plan.done(7, 0)
    assert [plan.take(7)[1], plan.take(7)[1]] == [2, 3] and len(plan) == 0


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


def _die_once(x: int, marker: str) -> int:
    """Kills its worker the first time it runs item 2 (then, with `marker` "always", always)."""
    m = Path(marker)
    if x == 2 and (marker.endswith("always") or not m.exists()):
        m.touch()
        os._exit(1)
    return x * x


def test_a_dead_worker_s_items_are_rerun_once_in_a_new_pool(tmp_path):
    out = {item: (res, err) for item, res, err in
           run_all(partial(_die_once, marker=str(tmp_path / "once")), range(6), 2, "process")}
    assert out == {i: (i * i, None) for i in range(6)}  # nothing lost, nothing twice
    out = {item: (res, err) for item, res, err in
           run_all(partial(_die_once, marker=str(tmp_path / "always")), range(6), 2, "process")}
    assert out[2][0] is None and "died twice" in out[2][1]
    assert all(out[i] == (i * i, None) for i in (0, 1, 3, 4, 5))


def test_workers_end_when_the_process_that_started_them_is_killed(tmp_path):
    script = (
        "import os, sys, time\n"
        "from dataset.backends import run_all\n"
        "from tests.dataset.test_backends import _sleep_forever\n"
        "for _ in run_all(_sleep_forever, [sys.argv[1] + '/a', sys.argv[1] + '/b'], 2):\n"
        "    pass\n")
    main = subprocess.Popen([sys.executable, "-c", script, str(tmp_path)],
                            cwd=Path(__file__).parents[2])
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    pids = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    assert len(pids) == 2
    main.kill()  # as the OOM killer would: the pool gets no chance to shut down
    main.wait()
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in pids)


def _sleep_forever(path: str) -> None:
    Path(path + ".pid").write_text(str(os.getpid()))
    time.sleep(600)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie waiting for its parent counts as ended
        return f.read().split(") ")[1][0] != "Z"
