"""``fep-bullet data download`` / ``fep-bullet data info``: the Character Trajectories data set."""

from __future__ import annotations

import argparse

from ..letters import LETTERS, UCI_SHA256, UCI_URL, download, load


def _cmd_download(args: argparse.Namespace) -> int:
    path = download(args.dest, url=args.url or UCI_URL, sha256=UCI_SHA256, progress=not args.quiet)
    print(f"downloaded and verified (sha256 {UCI_SHA256[:12]}...): {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    data = load(args.data)
    counts = data.counts()
    print(f"{len(data)} samples from {data.source}")
    print("per letter: " + " ".join(f"{L}={counts[L]}" for L in LETTERS))
    return 0


def register(sub) -> None:
    p = sub.add_parser("data", help="the Character Trajectories data set: download or describe it")
    dsub = p.add_subparsers(dest="data_command", required=True, metavar="ACTION")
    d = dsub.add_parser("download", help="fetch UCI's mixoutALL_shifted.mat into the cache and check its sha256")
    d.add_argument("--dest", default=None, help="folder (default: $FEP_BULLET_DATA or the user cache folder)")
    d.add_argument("--url", default=None, help="alternative address of the same file")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_download)
    i = dsub.add_parser("info", help="load the data set and print its counts")
    i.add_argument("--data", default=None, help="folder or file (default: $FEP_BULLET_DATA or the cache)")
    i.set_defaults(func=_cmd_info)
