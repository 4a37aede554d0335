"""Reading speed: stiffcli's whole-topic reading against the libraries' per-message deserialisation.

For each format (MCAP, ROS 1 bag, ROS 2 bag with sqlite3 storage) writes one WrenchStamped topic of
``--messages`` messages into a temporary folder with the formats' own writers (stiffcli.io.writers),
then reads the force z of every message both ways, in this one run:

- stiffcli: ``open_message_log`` + ``load`` + ``extract`` (raw chunk/record/SQL reading, numpy decoding);
- the libraries: ``mcap`` + ``mcap-ros2-support`` ``iter_decoded_messages`` for MCAP, rosbags'
  ``AnyReader.messages`` + ``deserialize`` for the bags.

Each is timed ``--repeat`` times, alternating, and the best time of each is kept (the machine may be
shared). Prints messages/s of both and the ratio, and checks that both give the same numbers:

    python benchmarks/bench_read.py [--messages 200000] [--repeat 3] [--format mcap|bag|rosbag2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from stiffcli.io import open_message_log
from stiffcli.io.messages.paths import parse_path
from stiffcli.io.messages.topics import extract
from stiffcli.io.writers import EPOCH_NS, write_message_log

TOPIC = "/ft_sensor/wrench"
FORMATS = ("mcap", "bag", "rosbag2")
BOUND = 5.0  # issue 6: reading at least 5x the libraries' per-message deserialisation


def _write(path: Path, fmt: str, n: int) -> None:
    rng = np.random.default_rng(0)
    t_ns = EPOCH_NS + np.arange(n, dtype=np.int64) * 1_200_000
    write_message_log(path, fmt, t_ns, {"force": rng.standard_normal(n)})


def _ours(path: Path) -> np.ndarray:
    mlog = open_message_log(path)
    topic = mlog.load({TOPIC})[TOPIC]
    return extract(topic, parse_path(f"{TOPIC}.wrench.force.z"))


def _theirs(path: Path, fmt: str) -> np.ndarray:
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


def _timed(run: Callable[[], np.ndarray], times: list[float]) -> np.ndarray:
    t0 = time.perf_counter()
    out = run()
    times.append(time.perf_counter() - t0)
    return out


def bench(fmt: str, n: int, repeat: int) -> float:
    """Print the figures of one format; return the ratio."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / {"rosbag2": "bench", "bag": "bench.bag", "mcap": "bench.mcap"}[fmt]
        t0 = time.perf_counter()
        _write(path, fmt, n)
        print(f"{fmt}: wrote {n} WrenchStamped messages in {time.perf_counter() - t0:.1f} s")
        t_ours: list[float] = []
        t_theirs: list[float] = []
        for _ in range(repeat):
            ours = _timed(lambda: _ours(path), t_ours)
            theirs = _timed(lambda: _theirs(path, fmt), t_theirs)
            if not np.array_equal(ours, theirs):
                raise SystemExit(f"{fmt}: the two paths disagree")
    best_ours, best_theirs = min(t_ours), min(t_theirs)
    other = "mcap-ros2-support decoder" if fmt == "mcap" else "rosbags deserialize"
    ratio = best_theirs / best_ours
    print(f"  stiffcli whole-topic read     {n / best_ours:14,.0f} messages/s  ({best_ours:.3f} s)")
    print(f"  {other:<29} {n / best_theirs:14,.0f} messages/s  ({best_theirs:.3f} s)")
    print(f"  ratio: {ratio:.1f}x (bound {BOUND:.0f}x: {'met' if ratio >= BOUND else 'NOT met'})")
    return ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--messages", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--format", choices=FORMATS, default=None, help="one format (default: all three)")
    args = ap.parse_args()
    ratios = {fmt: bench(fmt, args.messages, args.repeat) for fmt in ([args.format] if args.format else FORMATS)}
    print("ratios: " + ", ".join(f"{fmt} {r:.1f}x" for fmt, r in ratios.items()))
    if min(ratios.values()) < BOUND:
        raise SystemExit(f"a ratio is below {BOUND:.0f}x")


if __name__ == "__main__":
    main()
