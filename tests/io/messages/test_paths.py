"""Signal paths as Foxglove and PlotJuggler write them: /topic.field.sub, /topic.data[2], /js.position[joint]."""

from __future__ import annotations

import pytest

from stiffcli.errors import ConfigError
from stiffcli.io.messages.paths import Field, Index, NameIndex, parse_path


@pytest.mark.parametrize(
    ("text", "topic", "steps", "field_path"),
    [
        (
            "/ft_sensor/wrench.wrench.force.z",
            "/ft_sensor/wrench",
            (Field("wrench"), Field("force"), Field("z")),
            "wrench.force.z",
        ),
        ("/cmd.data[2]", "/cmd", (Field("data"), Index(2)), "data[2]"),
        ("/cmd.data[ 12 ]", "/cmd", (Field("data"), Index(12)), "data[ 12 ]"),
        ("/force_controller/command.data", "/force_controller/command", (Field("data"),), "data"),
        ("/a/b_c/d-e.x_1", "/a/b_c/d-e", (Field("x_1"),), "x_1"),
        (
            "/arm.layout.dim[0].size",
            "/arm",
            (Field("layout"), Field("dim"), Index(0), Field("size")),
            "layout.dim[0].size",
        ),
        ("  /cmd.data  ", "/cmd", (Field("data"),), "data"),  # surrounding blanks from a config value
        ("rosout.level", "rosout", (Field("level"),), "level"),  # a topic recorded without the leading slash
        (
            "ft_sensor/wrench.wrench.force.z",
            "ft_sensor/wrench",
            (Field("wrench"), Field("force"), Field("z")),
            "wrench.force.z",
        ),
    ],
)
def test_parse_examples(text, topic, steps, field_path):
    path = parse_path(text)
    assert path.topic == topic
    assert path.steps == steps
    assert path.field_path == field_path
    assert str(path) == text.strip()


@pytest.mark.parametrize(
    "text",
    [
        "/joint_states.position[elbow_joint]",
        '/joint_states.position["elbow_joint"]',
        "/joint_states.position['elbow_joint']",
        "/joint_states.position[ elbow_joint ]",
    ],
)
def test_joint_name_index_quoted_and_bare(text):
    path = parse_path(text)
    assert path.topic == "/joint_states"
    assert path.steps == (Field("position"), NameIndex("elbow_joint"))


def test_quoted_name_may_hold_characters_a_bare_name_cannot():
    path = parse_path('/joint_states.effort["arm/joint 2"]')
    assert path.steps == (Field("effort"), NameIndex("arm/joint 2"))


def test_digits_are_an_index_and_a_name_is_a_name():
    assert parse_path("/js.position[1]").steps[1] == Index(1)
    assert parse_path("/js.position[j1]").steps[1] == NameIndex("j1")
    assert parse_path('/js.position["1"]').steps[1] == NameIndex("1")  # quoted: a joint called "1"


@pytest.mark.parametrize(
    ("text", "says"),
    [
        (".wrench.force.z", "must start with a topic"),
        ("", "must start with a topic"),
        ("/ft_sensor/wrench", "no field"),  # a topic but no field
        ("/cmd[2]", "index must follow a field"),  # index first
        ("/js[elbow_joint]", "index must follow a field"),
        ("/cmd.data[", "cannot parse"),
        ("/cmd.data[]", "cannot parse"),
        ("/cmd.1data", "cannot parse"),
        ("/cmd..data", "cannot parse"),
        ("/cmd.data]", "cannot parse"),
        ("/cmd.data x", "cannot parse"),
        ("/cmd.data;rm", "cannot parse"),
        ('/js.position["elbow]', "cannot parse"),
    ],
)
def test_errors_are_config_errors(text, says):
    with pytest.raises(ConfigError, match=says) as info:
        parse_path(text)
    assert isinstance(info.value, ValueError)  # ConfigError mixes in ValueError
