"""Reading speed: stiffcli's whole-topic numpy decoding against rosbags' per-message deserialize.

Writes a ROS 2 bag (sqlite3) with one WrenchStamped topic of ``--messages`` messages into a temporary
folder, then reads the force z of every message both ways, in this one run:

    python benchmarks/bench_read.py [--messages 1000000] [--format rosbag2|bag|mcap]

and prints messages/s of each and their ratio. Both paths read the same raw bytes from the file;
they differ in how the payloads become numbers.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from stiffcli.io import open_message_log
from stiffcli.io.paths import parse_path
from stiffcli.io.topics import extract
from stiffcli.io.writers import EPOCH_NS, write_message_log

TOPIC = "/ft_sensor/wrench"


def _write(path: Path, fmt: str, n: int) -> None:
    rng = np.random.default_rng(0)
    t_ns = EPOCH_NS + np.arange(n, dtype=np.int64) * 1_200_000
    write_message_log(path, fmt, t_ns, {"force": rng.standard_normal(n)})


def _ours(path: Path) -> np.ndarray:
    mlog = open_message_log(path)
    topic = mlog.load({TOPIC})[TOPIC]
    return extract(topic, parse_path(f"{TOPIC}.wrench.force.z"))


def _rosbags(path: Path, fmt: str) -> np.ndarray:
    if fmt == "mcap":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            return np.array([m.wrench.force.z for _, _, _, m in reader.iter_decoded_messages(topics=[TOPIC])])
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if fmt == "bag" else Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        return np.array([reader.deserialize(raw, c.msgtype).wrench.force.z for c, _, raw in reader.messages(conns)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--format", choices=["rosbag2", "bag", "mcap"], default="rosbag2")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / {"rosbag2": "bench", "bag": "bench.bag", "mcap": "bench.mcap"}[args.format]
        t0 = time.perf_counter()
        _write(path, args.format, args.messages)
        print(f"wrote {args.messages} WrenchStamped messages as {args.format} in {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        ours = _ours(path)
        t_ours = time.perf_counter() - t0
        t0 = time.perf_counter()
        theirs = _rosbags(path, args.format)
        t_theirs = time.perf_counter() - t0
    if not np.array_equal(ours, theirs):
        raise SystemExit("the two paths disagree")
    n = args.messages
    other = "mcap-ros2-support decoder" if args.format == "mcap" else "rosbags deserialize"
    print(f"stiffcli whole-topic decode   {n / t_ours:14,.0f} messages/s  ({t_ours:.2f} s)")
    print(f"{other:<29} {n / t_theirs:14,.0f} messages/s  ({t_theirs:.2f} s)")
    print(f"ratio: {t_theirs / t_ours:.1f}x")


if __name__ == "__main__":
    main()
