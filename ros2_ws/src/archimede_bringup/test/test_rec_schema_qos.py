"""Schema text from the installed .msg files, and QoS <-> offered_qos_profiles YAML."""

from __future__ import annotations

import re

import pytest
import yaml

from archimede_description.bag.qos import (
    DEFAULT,
    INFINITE_NS,
    Qos,
    QosYamlError,
    adapt_to_offers,
    for_listeners,
    for_playback,
    from_yaml,
    history_upgrade,
    to_yaml,
)
from archimede_description.bag.schema import (
    DELIMITER,
    SchemaNotFound,
    ament_prefixes,
    nested_types,
    ros2msg_text,
)


def _sections(text: str) -> dict[str, str]:
    parts = text.split(DELIMITER + "\n")
    out = {"<top>": parts[0]}
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        assert header.startswith("MSG: "), header
        out[header[5:]] = body
    return out


def test_odometry_text_carries_every_nested_definition_once():
    sections = _sections(ros2msg_text("nav_msgs/msg/Odometry"))
    assert "geometry_msgs/PoseWithCovariance pose" in sections["<top>"]
    expected = {"std_msgs/msg/Header", "builtin_interfaces/msg/Time"} | {
        f"geometry_msgs/msg/{t}" for t in ("PoseWithCovariance", "Pose", "Point", "Quaternion",
                                          "TwistWithCovariance", "Twist", "Vector3")}
    assert set(sections) - {"<top>"} == expected
    # Time with signed seconds, so decoders do not fall back to their uint32 guess.
    assert re.search(r"^int32 sec", sections["builtin_interfaces/msg/Time"], re.M)


def test_short_names_and_same_package_references_resolve():
    assert ros2msg_text("sensor_msgs/JointState") == ros2msg_text("sensor_msgs/msg/JointState")
    # geometry_msgs/Twist says `Vector3 linear`: same-package type without a package prefix.
    assert nested_types("Vector3  linear\nfloat64[36] c\nstring<=8 s\nint8 K=1 # note", "geometry_msgs") == [
        "geometry_msgs/msg/Vector3"]


def test_project_messages_are_found_through_the_workspace_index():
    sections = _sections(ros2msg_text("archimede_msgs/msg/WheelCommands"))
    assert "float64[4] steer_angle" in sections["<top>"]
    assert "std_msgs/msg/Header" in sections


@pytest.mark.parametrize("name, fragment", [
    ("no_such_pkg/msg/Thing", "share/no_such_pkg/msg/Thing.msg"),
    ("std_msgs/msg/NoSuchType", "share/std_msgs/msg/NoSuchType.msg"),
    ("not a type", "not a message type name"),
])
def test_unknown_types_name_what_is_missing(name, fragment):
    with pytest.raises(SchemaNotFound, match=re.escape(fragment)):
        ros2msg_text(name)


def test_missing_dependency_names_the_chain(tmp_path):
    msg = tmp_path / "share/demo_pkg/msg"
    msg.mkdir(parents=True)
    (msg / "Outer.msg").write_text("other_pkg/Inner inner\n")
    with pytest.raises(SchemaNotFound, match="demo_pkg/msg/Outer needs other_pkg/msg/Inner"):
        ros2msg_text("demo_pkg/msg/Outer", prefixes=(tmp_path,))


def test_qos_yaml_round_trip_in_rosbag2_form():
    offers = [Qos(history="unknown", depth=0, durability="transient_local"),
              Qos(reliability="best_effort", deadline_ns=1_500_000_000)]
    text = to_yaml(offers)
    parsed = yaml.safe_load(text)
    assert parsed[0]["durability"] == "transient_local"
    assert parsed[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert parsed[1]["deadline"] == {"sec": 1, "nsec": 500000000}
    assert from_yaml(text) == offers
    assert to_yaml([]) == "[]" and from_yaml("[]") == []


def test_qos_yaml_reads_the_legacy_integer_form():
    legacy = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n"
              "  deadline: {sec: 2147483647, nsec: 4294967295}\n  lifespan: {sec: 0, nsec: 0}\n"
              "  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n"
              "  avoid_ros_namespace_conventions: false\n")
    (qos,) = from_yaml(legacy)
    assert (qos.history, qos.reliability, qos.durability, qos.liveliness) == (
        "unknown", "reliable", "transient_local", "automatic")
    assert qos.deadline_ns == qos.lifespan_ns == INFINITE_NS


@pytest.mark.parametrize("text, fragment", [
    ("{a: 1", "not YAML"),
    ("history: keep_last", "expected a list"),
    ("- 3", "not a mapping"),
    ("- reliability: sometimes", "reliability 'sometimes'"),
    ("- durability: 9", "durability code 9"),
    ("- deadline: 5", "deadline must be a mapping"),
])
def test_bad_qos_yaml_is_refused_with_the_reason(text, fragment):
    with pytest.raises(QosYamlError, match=re.escape(fragment)):
        from_yaml(text)


def test_recorder_adapts_to_the_weakest_publisher_like_rosbag2():
    latched = Qos(durability="transient_local")
    sensor = Qos(reliability="best_effort")
    assert adapt_to_offers([latched, latched], 50) == (Qos(depth=50, durability="transient_local"), None)
    qos, warning = adapt_to_offers([latched, Qos()], 50)
    assert qos.durability == "volatile" and "volatile" in warning
    qos, warning = adapt_to_offers([sensor, Qos()], 50)
    assert qos.reliability == "best_effort" and "best_effort" in warning
    assert adapt_to_offers([], 7) == (Qos(depth=7), None)


def _matches(offer: Qos, request: Qos) -> bool:
    """DDS request/offer compatibility for reliability and durability."""
    strength = {"best_effort": 0, "reliable": 1, "volatile": 0, "transient_local": 1}
    return (strength[offer.reliability] >= strength[request.reliability]
            and strength[offer.durability] >= strength[request.durability])


@pytest.mark.parametrize("requests", [
    [Qos()], [Qos(reliability="best_effort")], [Qos(), Qos(reliability="best_effort")],
    [Qos(durability="transient_local")], [Qos(durability="transient_local"), Qos()],
    [Qos(durability="transient_local", reliability="best_effort"), Qos(durability="transient_local")],
])
def test_a_topic_subscribed_ahead_matches_every_publisher_its_listeners_could_hear(requests):
    chosen = for_listeners(requests, 40)
    assert chosen.depth == 40
    offers = [Qos(reliability=r, durability=d) for r in ("reliable", "best_effort")
              for d in ("volatile", "transient_local")]
    for offer in offers:
        if any(_matches(offer, r) for r in requests):
            assert _matches(offer, chosen), (offer, chosen)
    # and it asks no less than that: reliable and latched whenever every listener does
    assert (chosen.reliability == "reliable") == all(r.reliability == "reliable" for r in requests)
    latched = all(r.durability == "transient_local" for r in requests)
    assert (chosen.durability == "transient_local") == latched


def test_a_topic_subscribed_ahead_is_subscribed_again_only_for_a_history_it_could_not_take():
    volatile, latched = Qos(durability="volatile"), Qos(durability="transient_local")
    lossy_latched = Qos(durability="transient_local", reliability="best_effort")
    again = history_upgrade(volatile, [latched, lossy_latched], 40)
    assert (again.durability, again.reliability, again.depth) == ("transient_local", "best_effort", 40)
    assert history_upgrade(volatile, [latched, Qos()], 40) is None  # one volatile publisher keeps none for it
    assert history_upgrade(volatile, [], 40) is None  # no publisher known yet
    assert history_upgrade(latched, [latched], 40) is None  # it takes the history already


def test_player_replays_agreeing_offers_and_falls_back_on_disagreement():
    latched = Qos(history="unknown", depth=0, durability="transient_local")
    qos, warning = for_playback([latched, latched])
    assert (qos.durability, qos.history, qos.depth, warning) == ("transient_local", "keep_last", 10, None)
    qos, warning = for_playback([latched, Qos(reliability="best_effort")])
    assert qos == DEFAULT and "different QoS" in warning


def _installed_types() -> list[str]:
    found = set()
    for prefix in ament_prefixes():
        for msg in prefix.glob("share/*/msg/*.msg"):
            found.add(f"{msg.parent.parent.name}/msg/{msg.stem}")
    return sorted(found)


def test_every_installed_type_round_trips_through_a_file_and_mcap_ros2(tmp_path):
    """Each schema text the recorder would write lets an independent decoder read that type."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import serialize_message

    from archimede_bringup.recording.message_types import import_message_type
    from archimede_description.bag.writer import RecordingWriter, Topic

    types = _installed_types()
    assert {"sensor_msgs/msg/JointState", "archimede_msgs/msg/DriveCommand",
            "tf2_msgs/msg/TFMessage"} <= set(types)
    path = tmp_path / "all.mcap"
    writer = RecordingWriter(path)
    for i, name in enumerate(types):
        topic = f"/t{i}"
        writer.add_topic(Topic(topic, name, ros2msg_text(name).encode(), "[]"))
        writer.write(topic, serialize_message(import_message_type(name)()), i + 1)
    writer.close()
    decoded = {}
    with path.open("rb") as f:
        for schema, _channel, _message, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded[schema.name] = msg
    assert sorted(decoded) == types
