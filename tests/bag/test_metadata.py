"""metadata.yaml: rosbag2 version 9 as Jazzy writes it, rewritten atomically after each trial."""

import json
import re
import sys
from pathlib import Path

import pytest
import yaml
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from ruamel.yaml import YAML

from sma_nodes.bag import BagError, BagWriter, yamlfmt
from sma_nodes.bag.qos import normalize_qos

from . import CUSTOM, TOPICS, messages_per_trial, write_sample, write_sample_bag

SAMPLES = 20
HASH = re.compile(r"RIHS01_[0-9a-f]{64}\Z")
QOS_KEYS = [
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
]
INFO_KEYS = [
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
]


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("meta") / "trials"
    write_sample_bag(directory, 3, SAMPLES)
    return directory


def installed_hash(type_name: str) -> str:
    pkg, ns, name = type_name.split("/")
    document = json.loads((Path(sys.prefix) / "share" / pkg / ns / f"{name}.json").read_text())
    return next(h["hash_string"] for h in document["type_hashes"] if h["type_name"] == type_name)


def test_metadata_has_the_version_9_keys_and_types(bag_dir):
    document = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    assert list(document) == ["rosbag2_bagfile_information"]
    info = document["rosbag2_bagfile_information"]
    assert list(info) == INFO_KEYS  # rosbag2's own key order
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == [f"trials_{i}.mcap" for i in range(3)]
    assert info["message_count"] == 3 * messages_per_trial(SAMPLES)
    assert isinstance(info["duration"]["nanoseconds"], int)
    assert isinstance(info["starting_time"]["nanoseconds_since_epoch"], int)

    files = info["files"]
    assert [f["path"] for f in files] == info["relative_file_paths"]
    assert sum(f["message_count"] for f in files) == info["message_count"]
    for f in files:
        assert list(f) == ["path", "starting_time", "duration", "message_count"]
        assert isinstance(f["starting_time"]["nanoseconds_since_epoch"], int)
        assert isinstance(f["duration"]["nanoseconds"], int)
    end = max(
        f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"] for f in files
    )
    assert (
        info["starting_time"]["nanoseconds_since_epoch"]
        == files[0]["starting_time"]["nanoseconds_since_epoch"]
    )
    assert info["duration"]["nanoseconds"] == end - info["starting_time"]["nanoseconds_since_epoch"]

    custom = info["custom_data"]
    assert custom == {**CUSTOM, "rig_bag": "1"}
    assert all(isinstance(v, str) for v in custom.values())  # "1", not 1

    topics = info["topics_with_message_count"]
    assert [t["topic_metadata"]["name"] for t in topics] == [t.name for t in TOPICS]
    assert sum(t["message_count"] for t in topics) == info["message_count"]
    by_name = {}
    for item in topics:
        meta = item["topic_metadata"]
        assert list(meta) == [
            "name",
            "type",
            "serialization_format",
            "offered_qos_profiles",
            "type_description_hash",
        ]
        assert meta["serialization_format"] == "cdr"
        assert HASH.match(meta["type_description_hash"])
        assert meta["type_description_hash"] == installed_hash(meta["type"])
        profiles = meta["offered_qos_profiles"]
        assert isinstance(profiles, list) and len(profiles) == 1
        assert isinstance(profiles[0], dict) and list(profiles[0]) == QOS_KEYS
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            assert set(profiles[0][key]) == {"sec", "nsec"}
        by_name[meta["name"]] = profiles[0]
    assert {
        k: by_name["/rig/sensors"][k] for k in ("history", "depth", "reliability", "durability")
    } == {"history": "keep_last", "depth": 100, "reliability": "reliable", "durability": "volatile"}
    assert by_name["/diagnostics"]["durability"] == "transient_local"
    assert by_name["/clock"]["reliability"] == "best_effort"  # from an rclpy QoSProfile


def test_metadata_text_is_in_yaml_cpp_block_style_and_reads_with_ruamel(bag_dir):
    text = (bag_dir / "metadata.yaml").read_text()
    assert text.startswith(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
    )
    assert (
        "\n  topics_with_message_count:\n    - topic_metadata:\n        name: /rig/sensors\n"
        in text
    )
    assert "\n        offered_qos_profiles:\n          - history: keep_last\n" in text
    assert '\n  compression_format: ""\n' in text and '\n    rig_bag: "1"\n' in text
    assert YAML(typ="safe").load(text) == yaml.safe_load(text)  # rosbags' parser agrees


def test_metadata_is_rewritten_after_each_closed_trial_only(tmp_path):
    directory = tmp_path / "live"
    writer = BagWriter(directory, "live", TOPICS, CUSTOM)

    def listed():
        return yaml.safe_load((directory / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"
        ]["relative_file_paths"]

    assert listed() == []  # a valid, empty bag from the start
    for trial in range(2):
        writer.start_trial(trial)
        write_sample(writer, trial, 0)
        assert listed() == [f"live_{i}.mcap" for i in range(trial)]  # not the open file
        writer.end_trial()
        assert listed() == [f"live_{i}.mcap" for i in range(trial + 1)]
    writer.close()
    assert sorted(p.name for p in directory.iterdir()) == [
        "live_0.mcap",
        "live_1.mcap",
        "metadata.yaml",
    ]


def test_qos_profiles_from_rclpy_and_from_rmw_integers():
    profile = normalize_qos(qos_profile_sensor_data)
    assert profile == {
        "history": "keep_last",
        "depth": 5,
        "reliability": "best_effort",
        "durability": "volatile",
        "deadline": {"sec": 0, "nsec": 0},
        "lifespan": {"sec": 0, "nsec": 0},
        "liveliness": "system_default",
        "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False,
    }
    timed = normalize_qos(QoSProfile(depth=3, deadline=Duration(seconds=1, nanoseconds=5)))
    assert timed["deadline"] == {"sec": 1, "nsec": 5}
    version8 = normalize_qos(
        {
            "history": 1,
            "depth": 7,
            "reliability": 2,
            "durability": 1,
            "liveliness": 1,
            "lifespan": 2_500_000_000,
        }
    )
    assert (version8["reliability"], version8["durability"], version8["liveliness"]) == (
        "best_effort",
        "transient_local",
        "automatic",
    )
    assert version8["lifespan"] == {"sec": 2, "nsec": 500_000_000}
    with pytest.raises(BagError, match="reliability 'sometimes'"):
        normalize_qos({"reliability": "sometimes"})


@pytest.mark.parametrize(
    "value",
    [
        "1",
        "true",
        "no",
        "~",
        "",
        "2024-01-02",
        "a: b",
        "#x",
        "-",
        " pad",
        "1e3",
        "0x1F",
        "1:20",
        "é",
        "line\nbreak",
        "RIHS01_ab",
        "/rig/sensors",
    ],
)
def test_yaml_strings_read_back_as_strings(value):
    document = {"custom_data": {"k": value}, "list": [value, {"x": value}]}
    text = yamlfmt.dump(document)
    assert yaml.safe_load(text) == document
    assert YAML(typ="safe").load(text) == document
