#!/usr/bin/env python3
"""List the vehicle's flight logs and download one (or all) with MAVSDK 4.1's native
LogFiles plugin (the MAVLink log protocol: LOG_REQUEST_LIST / LOG_REQUEST_DATA), print JSON.

Usage:
    python gcs-scripts/log_download.py [--connect udpin://127.0.0.1:14540] [--out DIR]
        [--id N | --all | --list] [--timeout 120] [--list-tries 8]

Without --id/--all/--list the newest log is downloaded. Files are written to DIR (default
./logs) as `log_<id>_<date>.ulg`; MAVSDK refuses to overwrite, so an existing file is an
error, and a log of 0 bytes is not downloaded (MAVSDK: INVALID_ARGUMENT), it is reported
with "skipped".

What MAVSDK does (`src/mavsdk/plugins/log_files/log_files_impl.cpp`): it lists with one
LOG_REQUEST_LIST(0, 0xFFFF) and waits for every LOG_ENTRY, 5 s after the last one, without
asking again for a lost entry, so a lossy link can make the listing time out: it is tried
again here, up to --list-tries times. It downloads in chunks of 512 x 90 bytes and asks
again for what is missing itself (at the end of a chunk and every 0.5 s without data), so a
download survives loss on its own, bounded here by --timeout. MAVSDK does not require the
vehicle to be disarmed, and neither does this autopilot (PX4 serves logs while armed), but
the log of a flight in progress is still growing: its listed size is what is downloaded.

Output: {"entries": [{"id", "date", "size_bytes"}], "list_tries", "list_s",
"downloads": [{"id", "path", "size_bytes", "seconds", "kB_s"} | {"id", "skipped"}]}.
`list_logs`, `download` and `run` are importable; the classic-API twin is
log_download_classic.py.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

from mavsdk.plugins.log_files import LogFiles, LogFilesError, LogFilesResult

from mambo_gcs import mavsdk_link
from mambo_gcs.mavsdk_link import FlightError


def _stderr(text: str) -> None:
    print(text, file=sys.stderr)


def entry_dict(e) -> dict:
    return {"id": e.id, "date": e.date, "size_bytes": e.size_bytes}


def file_name(e) -> str:
    """`log_<id>_<date>.ulg`, the date's colons made file-name safe."""
    return f"log_{e.id}_{e.date.replace(':', '-')}.ulg"


def list_logs(log_files: LogFiles, tries: int = 8, log=_stderr) -> tuple[list, int, float]:
    """The vehicle's logs (MAVSDK Entry objects), the number of tries and the seconds it
    took. An empty list if the vehicle has none (NO_LOGFILES); FlightError after `tries`
    timeouts."""
    t0 = time.monotonic()
    for attempt in range(1, tries + 1):
        try:
            return log_files.get_entries(), attempt, time.monotonic() - t0
        except LogFilesError as e:
            if e.result == LogFilesResult.NO_LOGFILES:
                return [], attempt, time.monotonic() - t0
            if e.result != LogFilesResult.TIMEOUT:
                raise
            log(f"listing timed out (try {attempt} of {tries})")
    raise FlightError(f"no complete log listing in {tries} tries")


def download(log_files: LogFiles, entry, path: str, timeout: float = 120.0) -> float:
    """Download `entry` to `path` (which must not exist); the seconds it took. FlightError
    if MAVSDK reports a failure or nothing ends within `timeout` s (then the download is
    cancelled)."""
    done = threading.Event()
    outcome: dict = {}

    def on_progress(result, progress, _ud):
        if result == LogFilesResult.NEXT:
            return
        outcome["result"] = result
        done.set()

    t0 = time.monotonic()
    log_files.download_log_file_async(entry, path, on_progress)
    if not done.wait(timeout):
        try:
            log_files.cancel_download_log_file()
        except LogFilesError:
            pass
        raise FlightError(f"log {entry.id} not downloaded within {timeout} s")
    if outcome["result"] != LogFilesResult.SUCCESS:
        raise FlightError(f"log {entry.id}: {LogFilesResult(outcome['result']).name}")
    return time.monotonic() - t0


def run(system, out_dir: str, which: str = "newest", log_id: int | None = None,
        timeout: float = 120.0, list_tries: int = 8, log=_stderr) -> dict:
    """List, then download `which` ("newest", "all", "id" with `log_id`, or "none") into
    `out_dir`. Returns the report (module doc)."""
    log_files = LogFiles(system)
    entries, tries, list_s = list_logs(log_files, list_tries, log)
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
        path = os.path.join(out_dir, file_name(e))
        seconds = download(log_files, e, path, timeout)
        size = os.path.getsize(path)
        report["downloads"].append({"id": e.id, "path": path, "size_bytes": size,
                                    "seconds": round(seconds, 3),
                                    "kB_s": round(size / 1000 / max(seconds, 1e-6), 1)})
        log(f"log {e.id}: {size} bytes in {seconds:.2f} s")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=mavsdk_link.DEFAULT_URL,
                    help="autopilot URL (default %(default)s)")
    ap.add_argument("--out", default="logs", help="folder for the downloads")
    pick = ap.add_mutually_exclusive_group()
    pick.add_argument("--id", type=int, default=None, help="download this log")
    pick.add_argument("--all", action="store_true", help="download every log")
    pick.add_argument("--list", action="store_true", help="only list")
    ap.add_argument("--timeout", type=float, default=120.0, help="per download, s")
    ap.add_argument("--list-tries", type=int, default=8)
    args = ap.parse_args(argv)
    which = "none" if args.list else "all" if args.all else "id" if args.id is not None \
        else "newest"
    mavsdk_link.quiet_mavsdk_logs()
    try:
        with mavsdk_link.connect(args.connect, 15.0) as system:
            report = run(system, args.out, which, args.id, args.timeout, args.list_tries)
    except (FlightError, LogFilesError) as e:
        print(f"log_download: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
