"""Property-based probes of the inputs users hand over (hypothesis): a GenerateConfig JSON
object, drivecot-generate's arguments and a route file. Whatever the input, it is taken or
refused with a ValueError (an exit with a message for the CLI), never another exception, and a
refused CLI run writes nothing."""

from __future__ import annotations

import json
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dataset.config import GenerateConfig
from dataset.generate import main as generate_main
from scenarios.route_file import read_routes

FIELDS = [f for f in GenerateConfig.__dataclass_fields__]
JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6)
                    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=6), JSON, max_size=4))
def test_any_config_object_is_taken_or_refused_with_a_value_error(d):
    try:
        cfg = GenerateConfig.from_dict(d)
    except ValueError:
        return
    assert GenerateConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


@SETTINGS
@given(st.sampled_from(["--workers", "--limit", "--resolution", "--jpeg-quality", "--seed",
                        "--shard-mb", "--beta", "--cameras", "--round"]),
       st.text(string.ascii_letters + string.digits + "-.x ", max_size=8))
def test_bad_cli_values_exit_with_a_message_and_write_nothing(tmp_path, capsys, flag, value):
    out = tmp_path / "ds"
    args = ["--out", str(out), "--routes", "nowhere.xml", flag, value]  # (refused last)
    with pytest.raises(SystemExit) as e:
        generate_main(args)
    message = e.value.code if isinstance(e.value.code, str) else capsys.readouterr().err
    assert e.value.code not in (0, None) and message.strip()
    assert not out.exists()


XML = st.sampled_from([
    "<routes/>", "<routes><route/></routes>", "<routes><route id='1' town='urban:0'/></routes>",
    "<routes><route id='1' town='urban:x'><waypoints><position x='a' y='0' z='0'/>"
    "</waypoints></route></routes>",
    "<routes><route id='1' town='Town12'><waypoints><position x='0' y='0' z='0'/>"
    "<position x='50' y='0' z='0'/></waypoints><scenarios><scenario name='a' type='Nope'>"
    "<trigger_point x='0' y='0' z='0' yaw='0'/></scenario></scenarios></route></routes>",
    "<routes><route id='1' town='urban:0'><waypoints><position x='0' y='0' z='0'/>"
    "</waypoints><scenarios><scenario name='a' type='HardBreakRoute'>"
    "<trigger_point x='0' y='0' z='0' yaw='zz'/></scenario></scenarios></route></routes>",
])


@SETTINGS
@given(XML, st.integers(0, 60), st.text(max_size=3))
def test_a_damaged_route_file_is_refused_with_a_value_error(tmp_path, xml, cut, junk):
    path = Path(tmp_path) / "r.xml"
    path.write_text(xml[: len(xml) - cut] + junk)
    try:
        read_routes(path)
    except ValueError as e:
        assert str(path) in str(e) or "line" in str(e)
