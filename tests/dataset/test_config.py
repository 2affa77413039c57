"""GenerateConfig read from JSON and the generator's arguments: bad values fail up front,
naming the file, the field and the value, before anything is written."""

from __future__ import annotations

import json

import pytest

from dataset.config import GenerateConfig
from dataset.generate import main


@pytest.mark.parametrize(("fields", "match"), [
    ({"seed": "abc"}, "seed = 'abc' must be int"),
    ({"vehicles": "30"}, "vehicles = '30' must be int"),
    ({"lidar": "no"}, "lidar = 'no' must be bool"),
    ({"resolution": "704x384"}, r"resolution = '704x384' must be tuple\[int, int\]"),
    ({"resolution": [704]}, r"resolution = \(704,\) must be tuple\[int, int\]"),
    ({"cameras": ["CAM_FRONT", 3]}, r"cameras = \('CAM_FRONT', 3\) must be tuple\[str, \.\.\.\]"),
    ({"record_s": None}, "record_s = None must be float"),
    ({"beta": True}, "beta = True must be float"),
])
def test_a_config_file_with_a_wrong_type_names_file_field_and_value(tmp_path, fields, match):
    path = tmp_path / "gen.json"
    path.write_text(json.dumps(fields))
    with pytest.raises(ValueError, match=match) as e:
        GenerateConfig.from_file(path)
    assert str(path) in str(e.value)


def test_json_values_of_the_right_kind_are_taken():
    cfg = GenerateConfig.from_dict({"resolution": [448, 256], "cameras": ["CAM_FRONT"],
                                    "lead_m": 10, "lidar": False})
    assert cfg.resolution == (448, 256) and cfg.cameras == ("CAM_FRONT",)
    assert cfg.lead_m == 10 and GenerateConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize(("args", "match"), [
    (["--workers", "0"], "--workers 0: must be at least 1"),
    (["--limit", "0"], "--limit 0: must be at least 1"),
    (["--limit", "-1"], "--limit -1: must be at least 1"),
])
def test_bad_arguments_stop_before_anything_is_written(tmp_path, capsys, args, match):
    out = tmp_path / "ds"
    with pytest.raises(SystemExit) as e:
        main(["--out", str(out), *args])
    assert e.value.code == 2 and match in capsys.readouterr().err
    assert not out.exists()
