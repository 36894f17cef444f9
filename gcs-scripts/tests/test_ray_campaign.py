"""ray_campaign.py on a 2-node local Ray cluster: the shards fly as Ray tasks on both nodes
and the merge is byte for byte the one-machine campaign.

The cluster is two `ray start --block` processes on this machine (a head, and a second
node joining it with --address), one CPU each so that the shards spread, on loopback, with
their own ports (a block claimed under a lock, clear of the sitl tests' ports) and their own
temporary folder. Each is started in its own session and stopped by its process id (SIGTERM,
which stops its node's processes; then SIGKILL to whatever of its session is left), not with
`ray stop`, which would stop every Ray process on the machine, another test's cluster too.
Needs ray (gcs-scripts/requirements-ray.txt; tests/run-all.sh installs it).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import pytest

from conftest import ROOT, SCRIPTS, _ephemeral_range, sitl_bin

RAY = os.path.join(os.path.dirname(sys.executable), "ray")
SCRIPT = os.path.join(SCRIPTS, "ray_campaign.py")
# Blocks of 100 ports from 26000 (below the ephemeral range; the sitl tests' instances use
# 4560+i, 14540+i, 14580+i, 18570+i and 24550+i for i < 400).
PORT_BLOCK_BASE = 26000
PORT_BLOCKS = 30
# Offsets in a block: the head's ports, the second node's, and their worker port ranges.
HEAD = {"--port": 0, "--node-manager-port": 1, "--object-manager-port": 2,
        "--ray-client-server-port": 3, "--dashboard-agent-listen-port": 4,
        "--dashboard-agent-grpc-port": 5, "--runtime-env-agent-port": 6,
        "--metrics-export-port": 7, "--dashboard-port": 8}
SECOND = {"--node-manager-port": 11, "--object-manager-port": 12,
          "--dashboard-agent-listen-port": 14, "--dashboard-agent-grpc-port": 15,
          "--runtime-env-agent-port": 16, "--metrics-export-port": 17}
UNUSED = 9  # an offset nothing listens on: an unreachable cluster
WORKERS = {"head": (20, 49), "second": (50, 79)}


def _bindable(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def claim_port_block():
    """The base port of a free block of 100 and its lock (close it to release)."""
    lo, _ = _ephemeral_range()
    lock_dir = os.path.join(os.environ.get("TMPDIR") or "/tmp", "mambo-sitl")
    os.makedirs(lock_dir, exist_ok=True)
    for j in range(PORT_BLOCKS):
        base = PORT_BLOCK_BASE + 100 * j
        if base + 100 > lo:
            break
        fh = open(os.path.join(lock_dir, f"ray-ports-{base}.lock"), "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        if all(_bindable(base + i) for i in range(80)):
            return base, fh
        fh.close()
    raise RuntimeError("no free block of 100 ports for the Ray cluster")


def _session_pids(sids: set[int]) -> list[int]:
    """The processes whose session is one of `sids` (the cluster's nodes)."""
    pids = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", encoding="ascii", errors="replace") as fh:
                stat = fh.read()
        except OSError:
            continue
        # pid (comm) state ppid pgrp session ...: comm may hold spaces, so split after it.
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[3]) in sids:
            pids.append(int(name))
    return pids


def _wait_started(proc: subprocess.Popen, log: str, timeout_s: float = 120.0) -> None:
    """Until `ray start --block` says the node runs (bounded), or fail with its log."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with open(log, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
        if "Ray runtime started" in text:
            return
        if proc.poll() is not None:
            pytest.fail(f"ray start exited with code {proc.returncode}:\n{text[-3000:]}")
        time.sleep(0.2)
    pytest.fail(f"ray start did not start in {timeout_s:.0f} s:\n{text[-3000:]}")


PROBE = """
import json, sys, time, ray
ray.init(address=sys.argv[1], logging_level="ERROR", log_to_driver=False)
where = ray.remote(lambda: ray.get_runtime_context().get_node_id()).options(
    num_cpus=1, scheduling_strategy="SPREAD")
deadline = time.monotonic() + 60
while True:
    alive = [n["NodeID"] for n in ray.nodes() if n["Alive"]]
    took = set(ray.get([where.remote(), where.remote()])) if len(alive) >= 2 else set()
    if len(took) >= 2 or time.monotonic() > deadline:
        break
    time.sleep(0.2)
print(json.dumps({"alive": alive, "took": sorted(took)}))
"""


def _wait_port(proc: subprocess.Popen, log: str, port: int, timeout_s: float = 60.0) -> None:
    """Until 127.0.0.1:`port` takes a TCP connection (bounded), or fail with the log."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            pass
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    with open(log, encoding="utf-8", errors="replace") as fh:
        pytest.fail(f"no Ray GCS on port {port}:\n{fh.read()[-3000:]}")


@pytest.fixture
def ray_cluster():
    """A head and a second node on this machine: yields (address, the alive node ids, the
    nodes' TMPDIRs)."""
    base, lock = claim_port_block()
    temp_dir = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    address = f"127.0.0.1:{base}"
    procs = []

    node_tmp = {}

    def start(name: str, ports: dict, extra: list[str]) -> None:
        lo, hi = WORKERS[name]
        # Each node's own TMPDIR: where its tasks make their node-local folders.
        node_tmp[name] = os.path.join(temp_dir, f"{name}-tmp")
        os.makedirs(node_tmp[name])
        # 100 MB of object store each (the shard files are a few hundred kB), not 30 % of
        # the machine's memory.
        cmd = [RAY, "start", "--block", "--num-cpus", "1", "--node-ip-address", "127.0.0.1",
               "--object-store-memory", str(100 * 1000 * 1000),
               "--temp-dir", temp_dir, "--disable-usage-stats",
               "--include-log-monitor", "false",
               "--min-worker-port", str(base + lo), "--max-worker-port", str(base + hi),
               *extra]
        for flag, off in ports.items():
            cmd += [flag, str(base + off)]
        log = os.path.join(temp_dir, f"{name}.log")
        with open(log, "wb") as out:
            procs.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out,
                                          stderr=subprocess.STDOUT,
                                          env=dict(env, TMPDIR=node_tmp[name]),
                                          start_new_session=True))
        logs.append(log)

    logs = []
    try:
        start("head", HEAD, ["--head", "--include-dashboard", "false"])
        # The second node joins as soon as the head's GCS answers (its other processes
        # still starting): the two start side by side.
        _wait_port(procs[0], logs[0], base + HEAD["--port"])
        start("second", SECOND, ["--address", address])
        for proc, log in zip(procs, logs):
            _wait_started(proc, log)
        # Both nodes alive, as the cluster sees them (bounded wait for the second to join),
        # and both taking tasks: a pair of SPREAD tasks lands on two nodes (a node that has
        # just joined may not be in the scheduler's view yet).
        probe = subprocess.run([sys.executable, "-c", PROBE, address], capture_output=True,
                               text=True, timeout=120, env=env)
        assert probe.returncode == 0, probe.stderr
        seen = json.loads(probe.stdout.strip().splitlines()[-1])
        nodes = seen["alive"]
        assert len(nodes) == 2, f"alive nodes: {seen}"
        assert seen["took"] == sorted(nodes), f"not both nodes took a task: {seen}"
        yield address, nodes, list(node_tmp.values())
    finally:
        sids = {p.pid for p in procs}
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        left = _session_pids(sids)
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for p in procs:
            if p.poll() is None:
                p.wait(timeout=10)
        lock.close()
        shutil.rmtree(temp_dir, ignore_errors=True)
        assert not left, f"Ray processes left after SIGTERM (killed): {left}"
        assert not _session_pids(sids)


def _run_script(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT,
                          env=dict(os.environ, SITL_BIN=sitl_bin(),
                                   RAY_USAGE_STATS_ENABLED="0"))


def _shard_folders(node_tmps: list[str]) -> list[str]:
    """The shards' node-local temporary folders still there."""
    return [os.path.join(t, d) for t in node_tmps for d in os.listdir(t)
            if d.startswith("ray-campaign-")]


def test_ray_campaign_on_two_nodes_merges_to_the_one_machine_campaign(ray_cluster, tmp_path):
    address, nodes, node_tmps = ray_cluster
    one = tmp_path / "one"
    p = subprocess.run([sitl_bin(), "campaign", "--flights", "60", "--no-plots",
                        "--out", str(one)], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr

    out = tmp_path / "ray"
    r = _run_script("--address", address, "--flights", "60", "--shards", "4",
                    "--out", str(out), "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert (out / "summary.json").read_bytes() == (one / "summary.json").read_bytes()
    assert (out / "flights.json").read_bytes() == (one / "flights.json").read_bytes()
    assert len(json.loads((out / "flights.json").read_text())["flights"]) == 60
    assert _shard_folders(node_tmps) == []

    # Each shard says which node flew it: all four, on both nodes of the cluster.
    shards = json.loads((out / "shards" / "ray.json").read_text())["shards"]
    assert sorted(s["k"] for s in shards) == [1, 2, 3, 4]
    assert {s["node_id"] for s in shards} == set(nodes), (shards, r.stderr)
    assert sorted(p.name for p in (out / "shards").glob("flights-*-of-4.json")) == [
        f"flights-{k}-of-4.json" for k in range(1, 5)]

    # A shard that fails (a flag sitl refuses): its stderr, exit 1, no traceback.
    bad = _run_script("--address", address, "--flights", "8", "--shards", "2",
                      "--out", str(tmp_path / "bad"), "--levels", "abc")
    assert bad.returncode == 1, bad.stderr
    assert "ray_campaign: error: shard " in bad.stderr
    assert "invalid value 'abc' for '--levels" in bad.stderr
    assert "Traceback" not in bad.stderr
    assert not (tmp_path / "bad" / "summary.json").exists()
    # The shard that failed and the one cancelled after it left no folder behind.
    assert _shard_folders(node_tmps) == []


def test_ray_campaign_refuses_an_unreachable_cluster_and_bad_shard_counts(tmp_path):
    base, lock = claim_port_block()
    try:
        down = _run_script("--address", f"127.0.0.1:{base + UNUSED}", "--flights", "8",
                           "--shards", "2", "--out", str(tmp_path / "down"), timeout=60)
    finally:
        lock.close()
    assert down.returncode == 1, down.stderr
    assert "is not reachable" in down.stderr
    assert "Traceback" not in down.stderr

    for flights, shards, message in [("8", "9", "must not exceed --flights"),
                                     ("8", "0", "--shards must be at least 1"),
                                     ("0", "1", "--flights must be at least 1")]:
        r = _run_script("--address", "127.0.0.1:1", "--flights", flights, "--shards", shards,
                        "--out", str(tmp_path / "x"), timeout=60)
        assert r.returncode == 2, r.stderr
        assert message in r.stderr
        assert "Traceback" not in r.stderr
    r = _run_script("--address", "127.0.0.1:1", "--flights", "8", "--shards", "2",
                    "--out", str(tmp_path / "x"), "--shard", "1/2", timeout=60)
    assert r.returncode == 2 and "--shard is this script's work" in r.stderr
