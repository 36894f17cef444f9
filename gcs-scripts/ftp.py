#!/usr/bin/env python3
"""MAVLink FTP with MAVSDK 4.1.0's native binding: list the vehicle's root, download a
file, upload a file, and show that a path outside the FTP root is refused.

Usage:
    python gcs-scripts/ftp.py [--connect udpin://127.0.0.1:14540] [--list /]
        [--get /data/FILE] [--put LOCAL_FILE] [--to /data] [--out DIR] [--no-escape]
        [--timeout 30]

The vehicle's FTP root (docs/ftp.md) holds `log/` (flight logs: read, remove), `data/`
(read, write) and `@PARAM/param.pck` (all parameters, packed). With no --get/--put the
script lists `/`, downloads `/@PARAM/param.pck` and reports its size; --put uploads into
--to; then (unless --no-escape) it tries `/data/../../etc/passwd`, which the vehicle
refuses with NAK FileProtected, shown by MAVSDK as FtpResult.FILE_PROTECTED.

Functions (list_dir, download, upload, refused) are importable; tests/test_ftp.py uses them.
Every wait is bounded by `timeout` wall seconds.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

from mavsdk.plugins.ftp import FilesystemEntry, Ftp, FtpError, FtpResult

from mambo_gcs import mavsdk_link
from mambo_gcs.mavsdk_link import FlightError

ESCAPE = "/data/../../etc/passwd"


def list_dir(ftp: Ftp, path: str) -> list[tuple[str, str, int]]:
    """(name, "file" | "dir", size in bytes) of every entry of `path`, sorted by name.
    Raises FtpError (e.g. FILE_PROTECTED, FILE_DOES_NOT_EXIST)."""
    kinds = {FilesystemEntry.EntryType.FILE: "file",
             FilesystemEntry.EntryType.DIRECTORY: "dir"}
    data = ftp.list_directory(path)
    return sorted((e.name, kinds.get(e.entry_type, "?"), e.size_bytes) for e in data.entries)


def _transfer(start, what: str, timeout: float) -> None:
    """Run one callback-driven transfer; raise FtpError on its failure, FlightError if it
    does not end within `timeout` s."""
    done = threading.Event()
    outcome: list[FtpResult] = []

    def callback(result, progress, _user_data):
        if result == FtpResult.NEXT:
            return
        outcome.append(result)
        done.set()

    start(callback)
    if not done.wait(timeout):
        raise FlightError(f"{what}: no result within {timeout} s")
    if outcome[0] != FtpResult.SUCCESS:
        raise FtpError(outcome[0], what)


def download(ftp: Ftp, remote: str, local_dir: str, timeout: float = 30.0,
             burst: bool = True) -> str:
    """Download `remote` into `local_dir` (BurstReadFile, or ReadFile with burst=False);
    the local path."""
    os.makedirs(local_dir, exist_ok=True)
    _transfer(lambda cb: ftp.download_async(remote, local_dir, burst, cb),
              f"download {remote}", timeout)
    return os.path.join(local_dir, os.path.basename(remote.split("?")[0]))


def upload(ftp: Ftp, local: str, remote_dir: str, timeout: float = 30.0) -> str:
    """Upload `local` into `remote_dir` (CreateFile: an existing file is not replaced);
    the remote path."""
    _transfer(lambda cb: ftp.upload_async(local, remote_dir, cb),
              f"upload {local}", timeout)
    return remote_dir.rstrip("/") + "/" + os.path.basename(local)


def refused(ftp: Ftp, remote: str, local_dir: str, timeout: float = 30.0) -> FtpResult:
    """The FtpResult a download of `remote` fails with (FlightError if it succeeds)."""
    try:
        download(ftp, remote, local_dir, timeout)
    except FtpError as e:
        return e.result
    raise FlightError(f"{remote} was downloaded: the sandbox let it through")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL)
    ap.add_argument("--list", default="/", help="folder to list (default /)")
    ap.add_argument("--get", default="/@PARAM/param.pck", help="file to download")
    ap.add_argument("--put", help="local file to upload")
    ap.add_argument("--to", default="/data", help="folder to upload into")
    ap.add_argument("--out", default="out/ftp", help="local folder for downloads")
    ap.add_argument("--no-escape", action="store_true", help="skip the sandbox demo")
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args(argv)

    mavsdk_link.quiet_mavsdk_logs()
    with mavsdk_link.connect(args.connect, args.timeout) as system:
        ftp = Ftp(system)
        print(f"ls {args.list}")
        for name, kind, size in list_dir(ftp, args.list):
            print(f"  {'d' if kind == 'dir' else '-'} {size:>9} {name}")
        if args.get:
            path = download(ftp, args.get, args.out, args.timeout)
            print(f"get {args.get} -> {path} ({os.path.getsize(path)} B)")
        if args.put:
            remote = upload(ftp, args.put, args.to, args.timeout)
            print(f"put {args.put} -> {remote} ({os.path.getsize(args.put)} B)")
        if not args.no_escape:
            result = refused(ftp, ESCAPE, args.out, args.timeout)
            print(f"get {ESCAPE}: refused, {result.name}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (FlightError, FtpError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
