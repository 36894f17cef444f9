#!/usr/bin/env python3
"""A `sitl campaign` split into K shards flown as Ray tasks, then merged here.

Usage:
    python gcs-scripts/ray_campaign.py --address ADDR --flights N --shards K --out DIR
        [--sitl PATH] [--cpus-per-task C] [--config-dir DIR] [any `sitl campaign` flag]

Each shard k of K is one Ray task: on whichever node Ray places it, it runs
`sitl campaign --flights N --shard k/K --out <a node-local temporary folder> --no-plots
[flags]` and returns that shard's `flights-k-of-K.json` through Ray, as bytes (no shared
filesystem is needed). The shard files are written to DIR/shards/ (with ray.json: which
node flew each shard, in what wall time) and merged here with `sitl campaign --merge ...
--out DIR [flags]`, which writes the same `flights.json` and
`summary.json` as `sitl campaign --flights N --out DIR [flags]` on one machine, byte for
byte (and the figures, unless --no-plots).

  --address      the Ray cluster (`ray start --head` prints it: HOST:6379), or `auto`.
  --sitl         the `sitl` binary (default: $SITL_BIN, else `sitl` on PATH). It must exist
                 at that path on every node of the cluster (and here, for the merge); a bare
                 name is looked up on each node's PATH.
  --cpus-per-task  the Ray CPUs each shard claims and the worker threads it flies on
                 (`sitl campaign --threads C`, unless a --threads flag is given; default 1).
  --config-dir   the shipped configuration (scenarios, controllers, airframes) to fly: it is
                 sent to every task with the shard, so the nodes need only the binary
                 (default: ./config, else the one beside this script's folder). A --scenario
                 or --params given as a path must exist at that path on every node.

Every other flag goes to `sitl campaign` unchanged (--seed, --levels, --controllers,
--winds, --no-plots, --json, ...; new ones too). --shard and --merge are this script's work.
A shard that fails stops the campaign: its stderr is shown and the script exits non-zero.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tarfile
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


class CampaignError(Exception):
    """An expected failure: shown as one message, the script exits 1."""


def file_sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def resolve_binary(sitl: str) -> str | None:
    """The executable `sitl` names on this machine (a path, or a name on PATH); None if none."""
    if os.sep in sitl:
        return sitl if os.path.isfile(sitl) and os.access(sitl, os.X_OK) else None
    return shutil.which(sitl)


def has_flag(args: list[str], name: str) -> bool:
    """`name` (e.g. --threads) is among `args`, as `--threads 2` or `--threads=2`."""
    return any(a == name or a.startswith(name + "=") for a in args)


def pack_config(config_dir: str) -> bytes:
    """The configuration folder as a gzipped tar of its regular files (a few kB)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        tar.add(config_dir, arcname="config")
    return buf.getvalue()


def _die_with_parent() -> None:
    """In the sitl child: SIGTERM when the Ray worker that started it dies (Linux; elsewhere
    nothing), so that a cancelled or killed task leaves no shard flying."""
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, 15)  # 15: SIGTERM
    except (OSError, AttributeError):
        pass


class StopSignal:
    """A Ray actor (created by the driver) that the shards poll: set when the campaign stops
    early. A shard that sees it set, or cannot reach it (the driver is gone), stops its sitl,
    removes its temporary folder and only then returns, so the driver's wait for the shards'
    results is a wait for their clean-up. (A `ray.cancel` of a running task can resolve its
    result before the task has finished, and a task cancelled as it was being dispatched
    may still run: either left a shard's folder behind after the driver had exited.)"""

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set


def fly_shard(sitl: str, flags: list[str], k: int, n: int, config_tar: bytes | None,
              stop=None) -> dict:
    """Run shard k/n with the `sitl` binary of the node this runs on, until `stop` (a
    StopSignal actor handle) is set.

    Returns a dict: ok, k, node_id, host, wall_s, sha256, and either data (the bytes of
    flights-k-of-n.json) or error (the reason, with sitl's stderr, or "cancelled")."""
    import ray  # on the node, in the Ray worker

    ctx = ray.get_runtime_context()
    node_id = ctx.get_node_id()

    def cancelled() -> bool:
        try:
            if ctx.is_canceled():
                return True
        except (AttributeError, RuntimeError):
            pass
        if stop is None:
            return False
        try:
            return bool(ray.get(stop.is_set.remote(), timeout=5.0))
        except ray.exceptions.GetTimeoutError:
            return False
        except ray.exceptions.RayError:
            # The signal's owner, the driver, is gone: nobody will merge this shard.
            return True

    out = {"k": k, "node_id": node_id, "host": socket.gethostname(), "ok": False}
    if cancelled():
        out["error"] = "cancelled"
        return out
    exe = resolve_binary(sitl)
    if exe is None:
        out["error"] = f"no executable sitl binary at {sitl!r} on node {out['host']}"
        return out
    out["sha256"] = file_sha256(exe)
    with tempfile.TemporaryDirectory(prefix=f"ray-campaign-{k}-of-{n}-") as tmp:
        shard_out = os.path.join(tmp, "out")
        cmd = [exe, "campaign", *flags, "--shard", f"{k}/{n}", "--out", shard_out]
        if config_tar is not None:
            with tarfile.open(fileobj=io.BytesIO(config_tar), mode="r:gz") as tar:
                tar.extractall(tmp, filter="data")
            cmd += ["--config-dir", os.path.join(tmp, "config")]
        t0 = time.monotonic()
        preexec = _die_with_parent if sys.platform.startswith("linux") else None
        with subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, preexec_fn=preexec) as proc:
            try:
                # In short waits, to see a cancel (ray.cancel of a running task sets a flag
                # in Ray 2.60, or raises KeyboardInterrupt here in older versions).
                while True:
                    try:
                        _, stderr_bytes = proc.communicate(timeout=0.5)
                        break
                    except subprocess.TimeoutExpired:
                        if cancelled():
                            proc.kill()
                            proc.wait()
                            out["error"] = "cancelled"
                            return out
            except BaseException:
                proc.kill()
                raise
        out["wall_s"] = time.monotonic() - t0
        if proc.returncode != 0:
            stderr = stderr_bytes.decode("utf-8", "replace").strip()
            out["error"] = (f"`{' '.join(cmd)}` exited with code {proc.returncode}"
                            + (f":\n{stderr}" if stderr else ""))
            return out
        path = os.path.join(shard_out, f"flights-{k}-of-{n}.json")
        try:
            with open(path, "rb") as fh:
                out["data"] = fh.read()
        except OSError as e:
            out["error"] = f"sitl wrote no shard file {path}: {e}"
            return out
    out["ok"] = True
    return out


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    p = argparse.ArgumentParser(
        description="Fly a sitl campaign as K shards on a Ray cluster and merge them here.",
        epilog="Every other flag goes to `sitl campaign` unchanged.", allow_abbrev=False)
    p.add_argument("--address", required=True, help="Ray cluster address (HOST:PORT or auto)")
    p.add_argument("--flights", type=int, required=True, help="flights in the campaign (N)")
    p.add_argument("--shards", type=int, required=True, help="shards, one Ray task each (K)")
    p.add_argument("--out", required=True, help="output folder (flights.json, summary.json)")
    p.add_argument("--sitl", default=os.environ.get("SITL_BIN") or "sitl",
                   help="the sitl binary, at this path on every node (default: $SITL_BIN, "
                        "else sitl on PATH)")
    p.add_argument("--cpus-per-task", type=int, default=1,
                   help="Ray CPUs per shard, and its worker threads (default 1)")
    p.add_argument("--config-dir", default=None,
                   help="configuration folder sent with every shard (default: ./config, "
                        "else the source tree's)")
    args, flags = p.parse_known_args(argv)
    if args.flights < 1:
        p.error(f"--flights must be at least 1 (got {args.flights})")
    if args.shards < 1:
        p.error(f"--shards must be at least 1 (got {args.shards})")
    if args.shards > args.flights:
        p.error(f"--shards ({args.shards}) must not exceed --flights ({args.flights}): "
                "a shard would fly nothing")
    if args.cpus_per_task < 1:
        p.error(f"--cpus-per-task must be at least 1 (got {args.cpus_per_task})")
    for own in ("--shard", "--merge"):
        if has_flag(flags, own):
            p.error(f"{own} is this script's work; give --shards K instead")
    return args, flags


def check_reachable(address: str, timeout_s: float = 10.0) -> None:
    """Fail fast when a HOST:PORT (or ray://HOST:PORT) address takes no TCP connection:
    ray.init would retry it for minutes. `auto` and other forms are left to Ray."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise CampaignError(f"the Ray cluster at {address} is not reachable ({e}); start it "
                            "with `ray start --head` and give the address it prints") from None


def default_config_dir() -> str | None:
    for d in (os.path.join(os.getcwd(), "config"), os.path.join(HERE, "..", "config")):
        if os.path.isdir(os.path.join(d, "scenarios")):
            return os.path.abspath(d)
    return None


def run(args: argparse.Namespace, flags: list[str]) -> int:
    local_sitl = resolve_binary(args.sitl)
    if local_sitl is None:
        raise CampaignError(f"no executable sitl binary at {args.sitl!r} here (--sitl PATH, "
                            "or SITL_BIN): the merge runs it locally")
    config_dir = args.config_dir or default_config_dir()
    if config_dir is not None and not os.path.isdir(config_dir):
        raise CampaignError(f"--config-dir {config_dir}: not a folder")
    try:
        config_tar = pack_config(config_dir) if config_dir else None
    except OSError as e:
        raise CampaignError(f"cannot read the configuration {config_dir}: {e}") from None
    shard_dir = os.path.join(args.out, "shards")
    try:  # before the cluster flies anything
        os.makedirs(shard_dir, exist_ok=True)
    except OSError as e:
        raise CampaignError(f"cannot create {shard_dir}: {e}") from None

    shard_flags = ["--flights", str(args.flights), *flags]
    if not has_flag(flags, "--no-plots"):
        shard_flags.append("--no-plots")
    if not has_flag(flags, "--threads"):
        shard_flags += ["--threads", str(args.cpus_per_task)]

    import logging

    try:
        import ray
        from tqdm import tqdm
    except ImportError as e:
        raise CampaignError(f"{e.name} is not installed: pip install -r "
                            f"{os.path.join(HERE, 'requirements-ray.txt')}") from None
    if __name__ != "__main__":
        # Imported (not run as a script): send fly_shard by value, as for a script, so
        # that the nodes need not import this module.
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    check_reachable(args.address)
    try:
        ray.init(address=args.address, logging_level=logging.ERROR, log_to_driver=False,
                 configure_logging=True)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise CampaignError(f"cannot connect to the Ray cluster at {args.address}: {e}") from None
    try:
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        most_cpus = max((n.get("Resources", {}).get("CPU", 0) for n in nodes), default=0)
        if most_cpus < args.cpus_per_task:
            raise CampaignError(f"--cpus-per-task {args.cpus_per_task}: no alive node of the "
                                f"cluster has that many CPUs (at most {most_cpus:g})")
        print(f"ray_campaign: {args.flights} flights in {args.shards} shards on "
              f"{len(nodes)} nodes ({sum(n['Resources'].get('CPU', 0) for n in nodes):g} CPUs)",
              file=sys.stderr)
        return fly_and_merge(ray, tqdm, args, shard_flags, flags, local_sitl, config_dir,
                             config_tar)
    finally:
        ray.shutdown()


def cancel_all(ray, stop, pending, timeout_s: float = 15.0) -> None:
    """Stop the shards still flying or queued (the StopSignal `stop`) and wait (bounded)
    until each has returned, i.e. has stopped its sitl and removed its temporary folder.
    Those that have not returned by then are cancelled through Ray as well."""
    refs = list(pending)
    if not refs:
        return
    try:
        ray.get(stop.set.remote(), timeout=timeout_s)
    except ray.exceptions.RayError:
        pass
    _, left = ray.wait(refs, num_returns=len(refs), timeout=timeout_s)
    for ref in left:
        ray.cancel(ref)
    if left:
        ray.wait(left, num_returns=len(left), timeout=timeout_s)


def fly_and_merge(ray, tqdm, args, shard_flags, flags, local_sitl, config_dir,
                  config_tar) -> int:
    task = ray.remote(fly_shard).options(num_cpus=args.cpus_per_task, max_retries=0,
                                         scheduling_strategy="SPREAD")
    tar_ref = ray.put(config_tar)
    stop = ray.remote(StopSignal).options(num_cpus=0).remote()
    t0 = time.monotonic()
    pending = {task.remote(args.sitl, shard_flags, k, args.shards, tar_ref, stop): k
               for k in range(1, args.shards + 1)}
    results = {}
    bar = tqdm(total=args.shards, unit="shard", desc="shards", file=sys.stderr)
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                k = pending.pop(ref)
                try:
                    r = ray.get(ref)
                except ray.exceptions.RayError as e:
                    r = {"k": k, "ok": False, "host": "?", "error": f"the Ray task failed: {e}"}
                if not r["ok"]:
                    cancel_all(ray, stop, pending)
                    raise CampaignError(f"shard {k}/{args.shards} failed on {r['host']}: "
                                        f"{r['error']}")
                results[k] = r
                bar.update(1)
    except KeyboardInterrupt:
        cancel_all(ray, stop, pending)
        raise
    finally:
        bar.close()
    wall = time.monotonic() - t0

    local_sha = file_sha256(local_sitl)
    for k, r in sorted(results.items()):
        if r["sha256"] != local_sha:
            print(f"ray_campaign: warning: shard {k} ran another sitl build on {r['host']} "
                  f"(sha256 {r['sha256'][:12]}, here {local_sha[:12]}): its flights may "
                  "differ from this machine's", file=sys.stderr)
    by_node = {}
    for k, r in sorted(results.items()):
        by_node.setdefault(r["node_id"], []).append(k)
    for node, ks in by_node.items():
        print(f"ray_campaign: node {node[:12]} ({results[ks[0]]['host']}) flew shards "
              f"{','.join(map(str, ks))}", file=sys.stderr)
    print(f"ray_campaign: {args.shards} shards in {wall:.1f} s wall", file=sys.stderr)

    shard_dir = os.path.join(args.out, "shards")
    files = []
    try:
        for k, r in sorted(results.items()):
            path = os.path.join(shard_dir, f"flights-{k}-of-{args.shards}.json")
            with open(path, "wb") as fh:
                fh.write(r["data"])
            files.append(path)
        # Where each shard flew (provenance; the tests check that the shards spread).
        with open(os.path.join(shard_dir, "ray.json"), "w", encoding="utf-8") as fh:
            json.dump({"address": args.address, "wall_s": round(wall, 3), "shards": [
                {"k": k, "node_id": r["node_id"], "host": r["host"],
                 "wall_s": round(r["wall_s"], 3), "sitl_sha256": r["sha256"]}
                for k, r in sorted(results.items())]}, fh, indent=1)
            fh.write("\n")
    except OSError as e:
        raise CampaignError(f"cannot write the shard files to {shard_dir}: {e}") from None

    cmd = [local_sitl, "campaign", "--merge", *files, "--out", args.out, *flags]
    if config_dir:
        cmd += ["--config-dir", config_dir]
    p = subprocess.run(cmd, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if p.returncode != 0:
        stderr = p.stderr.decode("utf-8", "replace").strip()
        raise CampaignError(f"the merge `{' '.join(cmd)}` exited with code {p.returncode}"
                            + (f":\n{stderr}" if stderr else ""))
    sys.stderr.write(p.stderr.decode("utf-8", "replace"))
    return 0


def main(argv: list[str] | None = None) -> int:
    args, flags = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(args, flags)
    except CampaignError as e:
        print(f"ray_campaign: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("ray_campaign: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
