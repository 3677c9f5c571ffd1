"""A bag cut off by a SIGKILL: at most 0.1 s lost, ``swingboard-bag reindex`` makes it whole
(rosbags and mcap's indexed reader open it, metadata.yaml counts what is there), and a
metadata.yaml path never leads out of the bag.

The kill is the file state the write-through writer leaves at any instant: the bag directory
is copied while the writer is still open (nothing buffered in the process, so this is exactly
what a SIGKILL leaves). Clock injected: 1 kHz messages over 1.5 s of writer time.
"""
import shutil

import yaml
from mcap.reader import make_reader
from std_msgs.msg import String
from rclpy.serialization import serialize_message

from swingboard_recorder.bag_reader import Bag
from swingboard_recorder.bag_writer import BagWriter
from swingboard_recorder.reindex import main as bag_main

TOPIC = "/swingboard/events"
CHUNK_INTERVAL = 0.04        # the shipped config/recorder.yaml value


def _killed_bag(tmp_path):
    clock = [0.0]
    writer = BagWriter(tmp_path / "live", "live", chunk_interval=CHUNK_INTERVAL, chunk_size=1 << 30,
                       metadata_interval=5.0, clock=lambda: clock[0])
    writer.add_topic(TOPIC, "std_msgs/msg/String")
    last = 0
    for i in range(1500):
        clock[0] = i * 0.001
        last = 1_000_000_000 + i * 1_000_000
        writer.write(TOPIC, serialize_message(String(data=f"m{i}")), last)
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)
    writer.close()
    return killed, last


def test_a_killed_bag_loses_at_most_0_1_s_and_reindex_makes_it_whole(tmp_path, capsys):
    killed, last_written = _killed_bag(tmp_path)
    with open(next(killed.glob("*.mcap")), "rb") as stream:   # before: indexed reading finds nothing
        try:
            before = sum(1 for _ in make_reader(stream).iter_messages())
        except Exception:
            before = 0
    assert before == 0
    assert bag_main(["reindex", str(killed)]) == 0
    assert "metadata.yaml rewritten" in capsys.readouterr().out
    with open(next(killed.glob("*.mcap")), "rb") as stream:
        times = [message.log_time for _, _, message in make_reader(stream).iter_messages()]
    assert times and (last_written - times[-1]) * 1e-9 <= 0.1, (last_written - times[-1]) * 1e-9
    metadata = yaml.safe_load((killed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["message_count"] == len(times)
    assert metadata["topics_with_message_count"][0]["message_count"] == len(times)

    from rosbags.highlevel import AnyReader
    with AnyReader([killed]) as reader:
        assert sum(1 for _ in reader.messages()) == len(times)
    assert not [p for p in Bag(killed).problems if "without summary" in p]


def test_metadata_paths_stay_inside_the_bag(tmp_path):
    killed, _ = _killed_bag(tmp_path)
    bag_main(["reindex", str(killed)])
    secret = tmp_path / "secret.mcap"
    shutil.copy(next(killed.glob("*.mcap")), secret)
    path = killed / "metadata.yaml"
    document = yaml.safe_load(path.read_text())
    document["rosbag2_bagfile_information"]["relative_file_paths"] = ["../secret.mcap", str(secret)]
    path.write_text(yaml.safe_dump(document))
    bag = Bag(killed)
    assert secret not in bag.files and all(p.parent == killed for p in bag.files)
    assert any("outside the bag" in p for p in bag.problems)
    bag_main(["reindex", str(killed)])      # a true metadata.yaml again (the conftest checks every bag)
    secret.unlink()
    assert Bag(killed).files == [next(killed.glob("*.mcap"))]
