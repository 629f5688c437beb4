"""``stewart-lm bag info|repair``: what a recording holds, and a crashed recording made a clean bag again."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    bag = sub.add_parser("bag", help="inspect or repair a recording",
                         description="info: storage files, messages per topic, time span (what `ros2 bag info` "
                                     "shows, read from the files). repair: turn a crashed recording into a clean "
                                     "bag (the cut file rewritten from its complete records, metadata.yaml "
                                     "rewritten from the files) and print what was lost.")
    bag.add_argument("action", choices=("info", "repair"))
    bag.add_argument("bag", help="a rosbag2 bag folder")
    bag.set_defaults(func=cmd_bag)


def cmd_bag(args: argparse.Namespace) -> int:
    from ..bag import StorageFile, read_messages, repair

    if args.action == "repair":
        print(repair(args.bag).format())
        return 0
    files: list[StorageFile] = []
    counts: dict[str, int] = {}
    stamps = []
    for topic, ns, _ in read_messages(args.bag, report=files):
        counts[topic] = counts.get(topic, 0) + 1
        stamps.append(ns)
    print(f"bag {args.bag}: {len(files)} storage files, {sum(counts.values())} messages"
          + (f" from {min(stamps) * 1e-9:.6f} s over {(max(stamps) - min(stamps)) * 1e-9:.3f} s" if stamps else ""))
    for f in files:
        print(f"  {f.path.name}: {f.messages} messages" + (f" ({f.cut})" if f.cut else ""))
    for topic, n in sorted(counts.items()):
        print(f"  {n:8d}  {topic}")
    return 0
