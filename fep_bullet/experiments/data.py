"""``fep-bullet data download`` / ``info`` / ``pack``: the Character Trajectories data set."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..letters import LETTERS, PACKED_SHA256, UCI_SHA256, UCI_URL, data_location, download, load, pack, read_packed


def _cmd_download(args: argparse.Namespace) -> int:
    path = download(args.dest, url=args.url or UCI_URL, sha256=UCI_SHA256, progress=not args.quiet)
    print(f"downloaded and verified (sha256 {UCI_SHA256[:12]}...): {path}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    data = load(args.data)
    counts = data.counts()
    print(f"{len(data)} samples from {data.source} ({data_location(args.data)[1]})")
    print("per letter: " + " ".join(f"{L}={counts[L]}" for L in LETTERS))
    print("per split: " + " ".join(f"{name}={len(data.split(name))}" for name in data.splits()))
    print(f"sha256 of the paths: {data.digest()}")
    return 0


def _cmd_pack(args: argparse.Namespace) -> int:
    digest = pack(args.folder, args.out)
    same = "the bundled copy's" if digest == PACKED_SHA256 else "not the bundled copy's"
    print(f"packed {len(read_packed(args.out))} samples from {args.folder} into {args.out}: "
          f"{Path(args.out).stat().st_size} bytes, sha256 {digest} ({same})")
    return 0


def register(sub) -> None:
    p = sub.add_parser("data", help="the Character Trajectories data set: download, describe or pack it")
    dsub = p.add_subparsers(dest="data_command", required=True, metavar="ACTION")
    d = dsub.add_parser("download", help="fetch UCI's mixoutALL_shifted.mat into the cache and check its sha256")
    d.add_argument("--dest", default=None, help="folder (default: $FEP_BULLET_DATA or the user cache folder)")
    d.add_argument("--url", default=None, help="alternative address of the same file")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_download)
    i = dsub.add_parser("info", help="load the data set and print its counts, where it was read and its digest")
    i.add_argument("--data", default=None,
                   help="folder or file (default: $FEP_BULLET_DATA, else the user cache folder if it holds data, "
                        "else the copy installed with fep-bullet)")
    i.set_defaults(func=_cmd_info)
    k = dsub.add_parser("pack", help="write UEA's per-dimension ARFF files as the compact file fep-bullet ships")
    k.add_argument("folder", help="folder of CharacterTrajectoriesDimension{1,2}_{TRAIN,TEST}.arff")
    k.add_argument("--out", required=True, help="file to write (fep_bullet/data/character_trajectories.npz)")
    k.set_defaults(func=_cmd_pack)
