"""config/foxglove-layout.json: every panel placed, every plotted field one the live server serves."""

import json
import re

from omr_rt import config as config_mod
from omr_rt.live.channels import STATS_SCHEMA, STATS_TOPIC
from omr_rt.live.commands import CMD_VEL_TOPIC, GOAL_TOPIC
from omr_rt.live.views import BOUNDS_SCHEMA, BOUNDS_TOPIC, LOG_TOPIC, VIEW_TOPICS
from omr_rt.logs import layout

from daemonrig import ROOT

LAYOUT = json.loads((ROOT / "config" / "foxglove-layout.json").read_text())
SCHEMAS = {**layout.CHANNELS, BOUNDS_TOPIC: BOUNDS_SCHEMA, STATS_TOPIC: STATS_SCHEMA}


def panels(node) -> list[str]:
    return [node] if isinstance(node, str) else panels(node["first"]) + panels(node["second"])


def test_every_panel_is_placed_once():
    placed = panels(LAYOUT["layout"])
    assert sorted(placed) == sorted(LAYOUT["configById"]) and len(set(placed)) == len(placed)
    kinds = {name.split("!")[0] for name in placed}
    assert {"Plot", "3D", "RosOut", "Teleop", "Parameters", "CallService"} <= kinds


def test_every_plotted_path_is_a_served_field():
    paths = [p["value"] for name, c in LAYOUT["configById"].items() if name.startswith("Plot!") for p in c["paths"]]
    assert len(paths) >= 20
    for path in paths:
        topic, field, index = re.fullmatch(r"(/[\w/]+)\.(\w+)(?:\[(\d)\])?", path).groups()
        schema = SCHEMAS[topic]["properties"][field]
        if index is not None:
            assert schema["type"] == "array" and int(index) < schema["maxItems"], path
        else:
            assert schema["type"] in ("number", "integer"), path
    plotted = set(paths)
    for figure in ("q", "q_d", "qdot", "tau"):  # figures 4-7, per axis
        assert all(f"/omr/state.{figure}[{i}]" in plotted for i in range(3)), figure
    assert all(f"/omr/bounds.{b}[{i}]" in plotted for b in ("lower", "upper") for i in range(3))


def test_the_3d_log_teleop_and_service_panels_use_what_the_server_offers():
    c = LAYOUT["configById"]
    three_d = next(v for k, v in c.items() if k.startswith("3D!"))
    assert set(three_d["topics"]) <= set(VIEW_TOPICS) and three_d["publish"]["poseTopic"] == GOAL_TOPIC
    assert next(v for k, v in c.items() if k.startswith("RosOut!"))["topicToRender"] == LOG_TOPIC
    teleop = next(v for k, v in c.items() if k.startswith("Teleop!"))
    assert teleop["topic"] == CMD_VEL_TOPIC
    # the deadman: a velocity holds [commands] timeout_s; the panel renews it at least twice meanwhile
    assert teleop["publishRate"] >= 2 / config_mod.load(None).commands.timeout_s
    assert {b["field"] for k, b in teleop.items() if k.endswith("Button")} <= {"linear-x", "linear-y", "angular-z"}
    assert next(v for k, v in c.items() if k.startswith("CallService!"))["serviceName"] == "status"
