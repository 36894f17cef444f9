#!/usr/bin/env python3
"""MAVLink FTP with the classic asyncio MAVSDK-Python API (mavsdk-grpc 4.0.5, imported as
`mavsdk_grpc`, with its own mavsdk_server): list the root, download a file, upload a file,
and show that a path outside the FTP root is refused. The native-API twin is ftp.py.

Usage:
    python gcs-scripts/ftp_classic.py [--connect udpin://127.0.0.1:14540] [--list /]
        [--get /@PARAM/param.pck] [--put LOCAL_FILE] [--to /data] [--out DIR]
        [--no-escape] [--timeout 30] [--mavsdk-server HOST:PORT] [--verbose]

See docs/ftp.md for the FTP root: `log/` (read, remove), `data/` (read, write),
`@PARAM/param.pck` (read). Functions (list_dir, download, upload, refused) are importable.
"""

from __future__ import annotations

import argparse
import os
import sys

from mavsdk_grpc.ftp import FilesystemEntry, FtpError

from mambo_gcs import classic_link
from mambo_gcs.mavsdk_link import FlightError

ESCAPE = "/data/../../etc/passwd"


async def list_dir(drone, path: str) -> list[tuple[str, str, int]]:
    """(name, "file" | "dir", size in bytes) of every entry of `path`, sorted by name."""
    kinds = {FilesystemEntry.EntryType.FILE: "file",
             FilesystemEntry.EntryType.DIRECTORY: "dir"}
    data = await drone.ftp.list_directory(path)
    return sorted((e.name, kinds.get(e.entry_type, "?"), e.size_bytes) for e in data.entries)


async def _drain(progress, what: str, timeout: float) -> None:
    async def run():
        async for _ in progress:
            pass
    await classic_link.bounded(what, run(), timeout)


async def download(drone, remote: str, local_dir: str, timeout: float = 30.0) -> str:
    """Download `remote` (burst) into `local_dir`; the local path. Raises FtpError."""
    os.makedirs(local_dir, exist_ok=True)
    await _drain(drone.ftp.download(remote, local_dir, True), f"download {remote}", timeout)
    return os.path.join(local_dir, os.path.basename(remote))


async def upload(drone, local: str, remote_dir: str, timeout: float = 30.0) -> str:
    """Upload `local` into `remote_dir`; the remote path. Raises FtpError."""
    await _drain(drone.ftp.upload(local, remote_dir), f"upload {local}", timeout)
    return remote_dir.rstrip("/") + "/" + os.path.basename(local)


async def refused(drone, remote: str, local_dir: str, timeout: float = 30.0):
    """The FtpResult.Result a download of `remote` fails with (FlightError if it works)."""
    try:
        await download(drone, remote, local_dir, timeout)
    except FtpError as e:
        return e._result.result
    raise FlightError(f"{remote} was downloaded: the sandbox let it through")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", default="/", help="folder to list (default /)")
    ap.add_argument("--get", default="/@PARAM/param.pck", help="file to download")
    ap.add_argument("--put", help="local file to upload")
    ap.add_argument("--to", default="/data", help="folder to upload into")
    ap.add_argument("--out", default="out/ftp", help="local folder for downloads")
    ap.add_argument("--no-escape", action="store_true", help="skip the sandbox demo")
    ap.add_argument("--timeout", type=float, default=30.0)

    async def run(drone, args):
        print(f"ls {args.list}")
        for name, kind, size in await list_dir(drone, args.list):
            print(f"  {'d' if kind == 'dir' else '-'} {size:>9} {name}")
        if args.get:
            path = await download(drone, args.get, args.out, args.timeout)
            print(f"get {args.get} -> {path} ({os.path.getsize(path)} B)")
        if args.put:
            remote = await upload(drone, args.put, args.to, args.timeout)
            print(f"put {args.put} -> {remote} ({os.path.getsize(args.put)} B)")
        if not args.no_escape:
            result = await refused(drone, ESCAPE, args.out, args.timeout)
            print(f"get {ESCAPE}: refused, {result.name}")

    return classic_link.run_main("ftp_classic", ap, run, argv)


if __name__ == "__main__":
    sys.exit(main())

