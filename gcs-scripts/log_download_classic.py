#!/usr/bin/env python3
"""List the vehicle's flight logs and download one (or all) with the classic asyncio
MAVSDK API (`from mavsdk_grpc import System`, pip mavsdk-grpc 4.0.5: mavsdk_server's
LogFiles plugin), print JSON. The twin of log_download.py (MAVSDK 4.1's native API).

Usage:
    python gcs-scripts/log_download_classic.py [--connect udpin://127.0.0.1:14540]
        [--out DIR] [--id N | --all | --list] [--timeout 120] [--list-tries 8]
        [--mavsdk-server HOST:PORT]

Without --id/--all/--list the newest log is downloaded, to DIR (default ./logs) as
`log_<id>_<date>.ulg` (mavsdk_server refuses to overwrite a file, and refuses logs of
0 bytes: those are reported as "skipped"). The listing is tried again after a timeout, up
to --list-tries times (mavsdk_server does not re-request lost LOG_ENTRY messages); each
download is bounded by --timeout (mavsdk_server re-requests lost data itself).

Output: the same report as log_download.py: {"entries": [{"id", "date", "size_bytes"}],
"list_tries", "list_s", "downloads": [{"id", "path", "size_bytes", "seconds", "kB_s"} |
{"id", "skipped"}]}. `list_logs`, `download` and `run` are importable coroutines.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time

from mavsdk_grpc.log_files import LogFilesError, LogFilesResult

from mambo_gcs import classic_link
from mambo_gcs.classic_link import FlightError


def _stderr(text: str) -> None:
    print(text, file=sys.stderr)


def entry_dict(e) -> dict:
    return {"id": e.id, "date": e.date, "size_bytes": e.size_bytes}


def file_name(e) -> str:
    """`log_<id>_<date>.ulg`, the date's colons made file-name safe."""
    return f"log_{e.id}_{e.date.replace(':', '-')}.ulg"


def _result(e: LogFilesError):
    return e._result.result  # the classic error keeps its LogFilesResult private


async def list_logs(drone, tries: int = 8, log=_stderr) -> tuple[list, int, float]:
    """The vehicle's logs, the number of tries and the seconds it took; [] if it has none;
    FlightError after `tries` timeouts."""
    t0 = time.monotonic()
    for attempt in range(1, tries + 1):
        try:
            # mavsdk_server times out itself (5 s without a LOG_ENTRY); 30 s is a backstop.
            entries = await classic_link.bounded("log entries", drone.log_files.get_entries(),
                                                 30.0)
            return entries, attempt, time.monotonic() - t0
        except LogFilesError as e:
            if _result(e) == LogFilesResult.Result.NO_LOGFILES:
                return [], attempt, time.monotonic() - t0
            if _result(e) != LogFilesResult.Result.TIMEOUT:
                raise
            log(f"listing timed out (try {attempt} of {tries})")
    raise FlightError(f"no complete log listing in {tries} tries")


async def download(drone, entry, path: str, timeout: float = 120.0) -> float:
    """Download `entry` to `path` (which must not exist); the seconds it took."""
    t0 = time.monotonic()

    async def follow():
        async for _progress in drone.log_files.download_log_file(entry, path):
            pass

    await classic_link.bounded(f"log {entry.id}", follow(), timeout)
    return time.monotonic() - t0


async def run(drone, out_dir: str, which: str = "newest", log_id: int | None = None,
              timeout: float = 120.0, list_tries: int = 8, log=_stderr) -> dict:
    """List, then download `which` ("newest", "all", "id" with `log_id`, or "none") into
    `out_dir`. Returns the report (module doc)."""
    entries, tries, list_s = await list_logs(drone, list_tries, log)
    report = {"entries": [entry_dict(e) for e in entries], "list_tries": tries,
              "list_s": round(list_s, 3), "downloads": []}
    if which == "none" or not entries:
        return report
    if which == "all":
        chosen = entries
    elif which == "id":
        chosen = [e for e in entries if e.id == log_id]
        if not chosen:
            raise FlightError(f"no log with id {log_id} (ids {[e.id for e in entries]})")
    else:
        chosen = [max(entries, key=lambda e: e.id)]
    os.makedirs(out_dir, exist_ok=True)
    for e in chosen:
        if e.size_bytes == 0:
            report["downloads"].append({"id": e.id, "skipped": "empty log"})
            continue
        path = os.path.abspath(os.path.join(out_dir, file_name(e)))
        seconds = await download(drone, e, path, timeout)
        size = os.path.getsize(path)
        report["downloads"].append({"id": e.id, "path": path, "size_bytes": size,
                                    "seconds": round(seconds, 3),
                                    "kB_s": round(size / 1000 / max(seconds, 1e-6), 1)})
        log(f"log {e.id}: {size} bytes in {seconds:.2f} s")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="logs", help="folder for the downloads")
    pick = ap.add_mutually_exclusive_group()
    pick.add_argument("--id", type=int, default=None, help="download this log")
    pick.add_argument("--all", action="store_true", help="download every log")
    pick.add_argument("--list", action="store_true", help="only list")
    ap.add_argument("--timeout", type=float, default=120.0, help="per download, s")
    ap.add_argument("--list-tries", type=int, default=8)

    async def flight(drone, args) -> None:
        which = "none" if args.list else "all" if args.all else \
            "id" if args.id is not None else "newest"
        report = await run(drone, args.out, which, args.id, args.timeout, args.list_tries)
        print(json.dumps(report, indent=2))

    return classic_link.run_main("log_download_classic", ap, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
