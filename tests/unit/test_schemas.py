"""The schema registry: ids map to files, good messages pass, bad ones fail with the path of the fault."""

import pytest

from configs.schemas import SCHEMA_DIR, SchemaError, load_schema, schema_path, validate_message

GOOD_HEADER = {
    "schema": "uav.camera_image/1", "stamp": 1.25, "seq": 3, "width": 640, "height": 480,
    "encoding": "bgr8", "fx": 320.0, "fy": 320.0, "cx": 320.0, "cy": 240.0,
}


def test_schema_id_maps_to_file() -> None:
    assert schema_path("uav.camera_image/1") == SCHEMA_DIR / "uav.camera_image.v1.json"
    with pytest.raises(SchemaError):
        schema_path("no-version")
    with pytest.raises(SchemaError):
        load_schema("uav.nothing/9")


def test_every_shipped_schema_is_valid_draft_2020_12() -> None:
    import json

    import jsonschema

    files = sorted(SCHEMA_DIR.glob("*.json"))
    assert files
    for f in files:
        jsonschema.Draft202012Validator.check_schema(json.loads(f.read_text()))


def test_good_message_passes_bad_ones_name_the_field() -> None:
    validate_message(GOOD_HEADER)
    with pytest.raises(SchemaError, match="encoding"):
        validate_message({**GOOD_HEADER, "encoding": "png"})
    with pytest.raises(SchemaError, match="width"):
        validate_message({**GOOD_HEADER, "width": 0})
    with pytest.raises(SchemaError, match="schema"):
        validate_message({"stamp": 1.0})
