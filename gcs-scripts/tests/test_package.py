"""The mambo_gcs package: installed (editable) into the venv, importable without path
tricks, and its pymavlink / MAVSDK 4.1 connections close at the end of a `with` block."""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys

import mambo_gcs
from conftest import ROOT, SCRIPTS, mission_path
from mambo_gcs import mavsdk_link
from mambo_gcs.pymavlink_link import connect


def test_the_package_is_installed_editable_from_this_checkout():
    assert importlib.metadata.version("mambo-gcs") == "0.1.0"
    assert os.path.dirname(mambo_gcs.__file__) == os.path.join(SCRIPTS, "mambo_gcs")
    # From another directory and without pytest's pythonpath, as a user's script would.
    done = subprocess.run([sys.executable, "-c", "import mambo_gcs.mission, mambo_gcs.classic_link,"
                           " mambo_gcs.mavsdk_link; print(mambo_gcs.__file__)"],
                          capture_output=True, text=True, timeout=60, cwd="/")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == mambo_gcs.__file__


def test_no_script_or_test_changes_the_import_path():
    offenders = []
    for folder, _dirs, files in os.walk(SCRIPTS):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                with open(path, encoding="utf-8") as fh:
                    if re.search(r"sys\.path\.(insert|append)", fh.read()):
                        offenders.append(os.path.relpath(path, ROOT))
    assert offenders == [], offenders


def test_connect_as_a_context_manager_closes_the_link(sitl_nolink):
    with connect(sitl_nolink.gcs_url, 15) as master:
        assert master.target_system == sitl_nolink.system_id
        assert master.target_component == 1
        assert master.port.fileno() >= 0
    assert master.port.fileno() == -1


def test_connect_as_a_plain_call_still_returns_the_open_link(sitl_nolink):
    master = connect(sitl_nolink.gcs_url, 15)
    try:
        hb = master.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None
    finally:
        master.close()


def test_upload_mission_cli_runs_by_path_from_any_directory(sitl_nolink, tmp_path):
    done = subprocess.run([sys.executable, os.path.join(SCRIPTS, "upload_mission.py"),
                           mission_path("square.waypoints"), "--connect", sitl_nolink.gcs_url,
                           "--readback", "--timeout", "10"],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "readback: 7 items, identical" in done.stdout


class _FakeMavsdk:
    destroyed = 0

    def destroy(self):
        self.destroyed += 1


def test_a_mavsdk_connection_unpacks_and_destroys_its_mavsdk_once_after_with():
    fake, system = _FakeMavsdk(), object()
    connection = mavsdk_link.Connection(fake, system)
    assert tuple(connection) == (fake, system)
    with connection as got:
        assert got is system
    connection.close()
    assert fake.destroyed == 1
