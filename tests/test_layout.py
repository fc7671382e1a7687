"""The Foxglove / Lichtblick layout document.

The JSON Schema below is transcribed from Lichtblick's TypeScript types (Lichtblick-Suite/lichtblick,
packages/suite-base/src): ``LayoutData`` (context/CurrentLayoutContext/actions.ts), ``PlaybackConfig``
(types/panels.ts), react-mosaic's ``MosaicNode``, ``PlotConfig`` / ``PlotPath``
(panels/Plot/utils/config.ts, util/time.ts), the Map panel's ``Config`` (panels/Map/config.ts), the
Log panel's ``Config`` (panels/Log/types.ts), ``RawMessagesPanelConfig`` (panels/RawMessages/types.ts)
and ``RendererConfig`` / ``FollowMode`` / the grid layer (panels/ThreeDeeRender/IRenderer.ts,
renderables/Grids.ts). The panel types are those of panels/index.ts.
"""

import copy
import json
import re

import jsonschema
import pytest

from tracker.exceptions import TrackerError
from tracker.record.layout import BUDGET_FIELDS, CHANNELS, GEOMETRY_FIELDS, OSM_TILE_URL, layout_document

PANEL_TYPES = {  # Lichtblick panels/index.ts (the built-in panels)
    "3D", "DiagnosticStatusPanel", "DiagnosticSummary", "Image", "Indicator", "Gauge", "Teleop", "map",
    "Parameters", "Plot", "Publish", "CallService", "RawMessages", "RosOut", "StateTransitions", "Table",
    "TopicGraph", "SourceInfo", "GlobalVariableSliderPanel", "NodePlayground", "Tab", "PlaybackPerformance",
}
TF_FRAMES = {"station_enu", "hexapod_base", "platform"}  # what tracker puts on /tf

_vec3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["configById", "globalVariables", "userNodes", "playbackConfig"],
    "properties": {
        "configById": {"type": "object", "propertyNames": {"pattern": "^[^!]+![^!]+$"},
                       "additionalProperties": {"type": "object"}},
        "layout": {"$ref": "#/$defs/mosaic"},
        "globalVariables": {"type": "object"},
        "userNodes": {"type": "object", "additionalProperties": {
            "type": "object", "required": ["name", "sourceCode"],
            "properties": {"name": {"type": "string"}, "sourceCode": {"type": "string"}}}},
        "playbackConfig": {"type": "object", "required": ["speed"], "properties": {"speed": {"type": "number"}}},
        "version": {"type": "number"},
    },
    "additionalProperties": False,
    "$defs": {
        "mosaic": {"oneOf": [
            {"type": "string"},
            {"type": "object", "required": ["first", "second", "direction"], "additionalProperties": False,
             "properties": {"first": {"$ref": "#/$defs/mosaic"}, "second": {"$ref": "#/$defs/mosaic"},
                            "direction": {"enum": ["row", "column"]},
                            "splitPercentage": {"type": "number", "minimum": 0, "maximum": 100}}},
        ]},
        "title": {"type": "string"},
        "plotPath": {"type": "object", "required": ["value", "enabled", "timestampMethod"],
                     "additionalProperties": False,
                     "properties": {"value": {"type": "string"}, "enabled": {"type": "boolean"},
                                    "timestampMethod": {"enum": ["receiveTime", "headerStamp"]},
                                    "color": {"type": "string", "pattern": "^#[0-9a-f]{6}$"},
                                    "label": {"type": "string"}, "showLine": {"type": "boolean"},
                                    "lineSize": {"type": "number"}}},
        "Plot": {"type": "object",
                 "required": ["paths", "showLegend", "legendDisplay", "showPlotValuesInLegend", "showXAxisLabels",
                              "showYAxisLabels", "isSynced", "xAxisVal", "sidebarDimension"],
                 "additionalProperties": False,
                 "properties": {"foxglovePanelTitle": {"$ref": "#/$defs/title"},
                                "paths": {"type": "array", "items": {"$ref": "#/$defs/plotPath"}, "minItems": 1},
                                "minXValue": {"type": "number"}, "maxXValue": {"type": "number"},
                                "minYValue": {"type": ["number", "string"]},
                                "maxYValue": {"type": ["number", "string"]},
                                "showLegend": {"type": "boolean"},
                                "legendDisplay": {"enum": ["floating", "top", "left", "none"]},
                                "showPlotValuesInLegend": {"type": "boolean"}, "showXAxisLabels": {"type": "boolean"},
                                "showYAxisLabels": {"type": "boolean"}, "isSynced": {"type": "boolean"},
                                "xAxisVal": {"enum": ["timestamp", "index", "custom", "currentCustom"]},
                                "followingViewWidth": {"type": "number"}, "sidebarDimension": {"type": "number"}}},
        "map": {"type": "object",
                "required": ["customTileUrl", "disabledTopics", "followTopic", "layer", "topicColors"],
                "additionalProperties": False,
                "properties": {"foxglovePanelTitle": {"$ref": "#/$defs/title"},
                               "center": {"type": "object", "required": ["lat", "lon"]},
                               "customTileUrl": {"type": "string"},
                               "disabledTopics": {"type": "array", "items": {"type": "string"}},
                               "followTopic": {"type": "string"},
                               "layer": {"enum": ["map", "satellite", "custom"]},
                               "topicColors": {"type": "object",
                                               "additionalProperties": {"type": "string", "pattern": "^#[0-9a-f]{6}$"}},
                               "zoomLevel": {"type": "number"},
                               "maxNativeZoom": {"enum": [18, 19, 20, 21, 22, 23, 24]}}},
        "RosOut": {"type": "object", "required": ["searchTerms", "minLogLevel"], "additionalProperties": False,
                   "properties": {"foxglovePanelTitle": {"$ref": "#/$defs/title"},
                                  "searchTerms": {"type": "array", "items": {"type": "string"}},
                                  "minLogLevel": {"type": "integer", "minimum": 0, "maximum": 5},
                                  "topicToRender": {"type": "string"},
                                  "nameFilter": {"type": "object"}}},
        "RawMessages": {"type": "object",
                        "required": ["diffEnabled", "diffMethod", "diffTopicPath", "showFullMessageForDiff",
                                     "topicPath"],
                        "additionalProperties": False,
                        "properties": {"foxglovePanelTitle": {"$ref": "#/$defs/title"},
                                       "diffEnabled": {"type": "boolean"},
                                       "diffMethod": {"enum": ["custom", "previous message"]},
                                       "diffTopicPath": {"type": "string"}, "expansion": {},
                                       "showFullMessageForDiff": {"type": "boolean"},
                                       "topicPath": {"type": "string"}, "fontSize": {"type": "number"}}},
        "3D": {"type": "object", "additionalProperties": False,
               "properties": {
                   "foxglovePanelTitle": {"$ref": "#/$defs/title"},
                   "cameraState": {"type": "object", "additionalProperties": False, "properties": {
                       "distance": {"type": "number"}, "perspective": {"type": "boolean"}, "phi": {"type": "number"},
                       "thetaOffset": {"type": "number"}, "target": _vec3, "targetOffset": _vec3,
                       "targetOrientation": {"type": "array", "items": {"type": "number"}, "minItems": 4,
                                             "maxItems": 4},
                       "fovy": {"type": "number"}, "near": {"type": "number"}, "far": {"type": "number"}}},
                   "followTf": {"type": "string"},
                   "fixedFrame": {"type": "string"},  # Foxglove's (foxglove-sdk foxglove.layouts ThreeDeeConfig)
                   "followMode": {"enum": ["follow-pose", "follow-position", "follow-none"]},
                   "scene": {"type": "object"},
                   "transforms": {"type": "object"},
                   "topics": {"type": "object", "additionalProperties": {"type": "object"}},
                   "layers": {"type": "object", "additionalProperties": {
                       "type": "object", "required": ["instanceId", "layerId"],
                       "properties": {"layerId": {"const": "foxglove.Grid"}, "frameId": {"type": "string"},
                                      "position": _vec3, "rotation": _vec3}}},
                   "publish": {"type": "object"},
                   "imageMode": {"type": "object"}}},
    },
}

# Lichtblick's message path, the part a layout of tracker uses: /topic.field or /topic.field[index]
_PATH = re.compile(r"(?P<topic>/[A-Za-z0-9_]+(?:/[A-Za-z0-9_]+)*)"
                   r"(?:\.(?P<field>[A-Za-z_][A-Za-z0-9_]*)(?:\[(?P<index>\d+)\])?)?\Z")


@pytest.fixture(scope="module")
def doc():
    return layout_document()


def leaves(node):
    if isinstance(node, str):
        return [node]
    return leaves(node["first"]) + leaves(node["second"])


def panels_of_type(doc, kind):
    return {pid: config for pid, config in doc["configById"].items() if pid.split("!")[0] == kind}


def message_paths(doc):
    """Every topic or message path named anywhere in the layout."""
    paths = []
    for pid, config in doc["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            paths += [p["value"] for p in config["paths"]]
        elif kind == "RawMessages":
            paths.append(config["topicPath"])
        elif kind == "RosOut":
            paths.append(config["topicToRender"])
        elif kind == "map":
            paths += list(config["topicColors"]) + config["disabledTopics"] + [config["followTopic"]] * bool(
                config["followTopic"])
        elif kind == "3D":
            paths += list(config["topics"])
    return paths


def check_path(path):
    match = _PATH.match(path)
    assert match, f"{path!r} is not a message path"
    topic, field, index = match["topic"], match["field"], match["index"]
    assert topic in CHANNELS, f"{path!r}: {topic} is not one of tracker's channels"
    if field is None:
        return
    fields = CHANNELS[topic]
    assert isinstance(fields, dict), f"{path!r}: {topic} is a Foxglove schema channel"
    assert field in fields, f"{path!r}: {topic} has no field {field}"
    if fields[field]:
        assert index is not None and int(index) < fields[field], f"{path!r}: index out of 0..{fields[field] - 1}"
    else:
        assert index is None, f"{path!r}: {field} is a scalar"


def test_is_json_and_the_same_every_call(doc):
    text = json.dumps(doc, indent=2, allow_nan=False)
    assert json.loads(text) == doc
    assert json.dumps(layout_document(), sort_keys=False) == json.dumps(doc, sort_keys=False)
    fresh = layout_document()
    fresh["configById"].clear()
    assert layout_document() == doc  # each call a new document


def test_matches_lichtblicks_layout_types(doc):
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    jsonschema.validate(doc, SCHEMA)
    for pid, config in doc["configById"].items():
        kind = pid.split("!")[0]
        assert kind in PANEL_TYPES, pid
        jsonschema.validate(config, {**SCHEMA["$defs"][kind], "$defs": SCHEMA["$defs"]})


def test_panel_ids_in_config_and_tree_are_the_same(doc):
    tree = leaves(doc["layout"])
    assert len(tree) == len(set(tree))
    assert set(tree) == set(doc["configById"])


def test_every_topic_path_is_a_tracker_channel(doc):
    paths = message_paths(doc)
    assert len(paths) > 40
    for path in paths:
        check_path(path)


@pytest.mark.parametrize("bad", ["/hexapod/legs.length_mm[6]", "/hexapod/legs.length_mm", "/hexapod/legs.t_s[0]",
                                 "/hexapod/legs.nope", "/nope.x", "/tf.transforms", "hexapod/legs"])
def test_the_path_check_catches_mistakes(bad):
    with pytest.raises(AssertionError):
        check_path(bad)


def series(doc, pid):
    return [p["value"] for p in doc["configById"][pid]["paths"]]


def test_the_plots(doc):
    legs = "/hexapod/legs"
    assert series(doc, "Plot!leg-lengths") == ([f"{legs}.length_mm[{i}]" for i in range(6)]
                                               + [f"{legs}.lower_mm[{i}]" for i in range(6)]
                                               + [f"{legs}.upper_mm[{i}]" for i in range(6)])
    assert series(doc, "Plot!leg-velocities") == [f"{legs}.velocity_mm_s[{i}]" for i in range(6)]
    assert series(doc, "Plot!tracking-error") == [f"/controller/tracking_error.error_mm[{i}]" for i in range(6)]
    assert series(doc, "Plot!pointing-budget") == [f"/pointing/budget.{f}" for f in BUDGET_FIELDS]
    assert len(BUDGET_FIELDS) == 9 and "total_rss_urad" in BUDGET_FIELDS and "budget_urad" in BUDGET_FIELDS
    assert series(doc, "Plot!pass-geometry") == [f"/pass/geometry.{f}" for f in GEOMETRY_FIELDS]
    assert set(GEOMETRY_FIELDS) == {"elevation_deg", "azimuth_deg", "range_km", "point_ahead_urad"}
    for config in panels_of_type(doc, "Plot").values():
        labels = [p["label"] for p in config["paths"]]
        assert len(labels) == len(set(labels))
        assert config["foxglovePanelTitle"]
    lengths = doc["configById"]["Plot!leg-lengths"]["paths"]
    assert [p["color"] for p in lengths[:6]] == [p["color"] for p in lengths[6:12]]  # a leg and its bounds


def test_the_3d_panel(doc):
    (config,) = panels_of_type(doc, "3D").values()
    assert config["fixedFrame"] == "station_enu" and config["followTf"] == "platform"
    assert config["followMode"] == "follow-position"  # orientation of the fixed frame, position of the platform
    assert {config["fixedFrame"], config["followTf"]} <= TF_FRAMES
    assert set(config["topics"]) == {"/hexapod/scene", "/tf"}
    assert all(t["visible"] for t in config["topics"].values())
    assert CHANNELS["/hexapod/scene"] == "foxglove.SceneUpdate" and CHANNELS["/tf"] == "foxglove.FrameTransforms"
    (grid,) = config["layers"].values()
    assert grid["frameId"] in TF_FRAMES


def test_the_map_log_and_raw_panels(doc):
    (map_config,) = panels_of_type(doc, "map").values()
    assert set(map_config["topicColors"]) == {"/satellite/location", "/station/location"}
    assert map_config["layer"] == "custom" and map_config["customTileUrl"] == OSM_TILE_URL
    assert OSM_TILE_URL == "https://tile.openstreetmap.org/{z}/{x}/{y}.png"
    (log,) = panels_of_type(doc, "RosOut").values()
    assert log["topicToRender"] == "/events" and CHANNELS["/events"] == "foxglove.Log"
    (raw,) = panels_of_type(doc, "RawMessages").values()
    assert raw["topicPath"] == "/hexapod/legs"


def test_tile_url_is_a_parameter():
    own = "https://tiles.example.org/osm/{z}/{x}/{y}.png"
    (config,) = panels_of_type(layout_document(tile_url=own), "map").values()
    assert config["layer"] == "custom" and config["customTileUrl"] == own
    (builtin,) = panels_of_type(layout_document(tile_url=None), "map").values()
    assert builtin["layer"] == "map" and builtin["customTileUrl"] == ""
    jsonschema.validate(layout_document(tile_url=None), SCHEMA)


@pytest.mark.parametrize("bad", ["https://{s}.tile.openstreetmap.org/{z}/{x}/{y}.png", "", 7])
def test_a_tile_url_lichtblick_would_refuse_is_one_line(bad):
    with pytest.raises(TrackerError) as error:
        layout_document(tile_url=bad)
    assert "\n" not in str(error.value)


def test_document_is_not_shared_state(doc):
    before = copy.deepcopy(doc)
    layout_document()["configById"]["Plot!leg-lengths"]["paths"].clear()
    assert layout_document() == before


@pytest.mark.parametrize("url, lacks", [("http://example.com/tiles", "lacks {z}, {x}, {y}"),
                                        ("https://t.example/{z}/{x}.png", "lacks {y}"),
                                        ("file:///tiles/{z}/{x}/{y}.png", "not a tile URL")])
def test_a_tile_url_without_its_placeholders_is_one_line(tmp_path, capsys, url, lacks):
    """Accepted and written into the layout before (a map with no tiles in the viewer)."""
    from helpers import run

    out = tmp_path / "layout.json"
    status, _, err = run(capsys, "layout", "--tile-url", url, "--out", str(out))
    err = err.strip()
    assert status == 2
    assert lacks in err and err.count("\n") == 0 and not out.exists()
