"""A loopback UDP proxy that loses a seeded fraction of the datagrams, both ways: "20 %
datagram loss" between the autopilot and a ground station on one machine.

The autopilot's API link sends to 127.0.0.1:(14540 + instance). The proxy binds that port
(the vehicle side), forwards what it keeps to the ground station at 127.0.0.1:CLIENT_PORT
from a socket of its own (the client side), and forwards the ground station's datagrams
back to the address the vehicle last sent from. So a client listens with
`udpin://127.0.0.1:CLIENT_PORT` instead of the API port.

Each datagram is dropped with probability `loss`, decided by `random.Random(seed)`, one
draw per datagram in arrival order (the same seed gives the same losses for the same
traffic order). The proxy is bounded: it stops after `max_seconds` of wall time or
`max_datagrams` datagrams, whichever comes first, and binds only 127.0.0.1.

    with LossyProxy(vehicle_port=14540, client_port=14640, loss=0.2, seed=1) as proxy:
        ... connect to udpin://127.0.0.1:14640 ...
    print(proxy.stats())

Command line: `python -m mambo_gcs.lossy --vehicle-port 14540 --client-port 14640
--loss 0.2 [--seed 1] [--max-seconds 600]` (prints the counts as JSON when it stops).
"""

from __future__ import annotations

import argparse
import json
import random
import selectors
import socket
import sys
import threading
import time

LOOPBACK = "127.0.0.1"


class LossyProxy:
    """The proxy (module doc), running in a thread between `start()` and `stop()`."""

    def __init__(self, vehicle_port: int, client_port: int, loss: float, seed: int = 1,
                 max_seconds: float = 600.0, max_datagrams: int = 5_000_000):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1): {loss}")
        self.loss = loss
        self.client = (LOOPBACK, client_port)
        self.max_seconds = max_seconds
        self.max_datagrams = max_datagrams
        self._rng = random.Random(seed)
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._vehicle_side.bind((LOOPBACK, vehicle_port))
            self._client_side.bind((LOOPBACK, 0))
        except OSError:
            self._close()
            raise
        self._vehicle: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # [kept, dropped] per direction.
        self.to_client = [0, 0]
        self.to_vehicle = [0, 0]

    def _close(self) -> None:
        self._vehicle_side.close()
        self._client_side.close()

    def __enter__(self) -> "LossyProxy":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        """Forward in a background thread."""
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop forwarding and close the sockets."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._close()

    def stats(self) -> dict:
        """Datagrams kept and dropped each way, and the measured loss fractions."""
        def frac(kd):
            return kd[1] / (kd[0] + kd[1]) if kd[0] + kd[1] else 0.0
        return {"loss": self.loss,
                "to_client": {"kept": self.to_client[0], "dropped": self.to_client[1],
                              "loss": round(frac(self.to_client), 4)},
                "to_vehicle": {"kept": self.to_vehicle[0], "dropped": self.to_vehicle[1],
                               "loss": round(frac(self.to_vehicle), 4)}}

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._vehicle_side, selectors.EVENT_READ, "vehicle")
        sel.register(self._client_side, selectors.EVENT_READ, "client")
        deadline = time.monotonic() + self.max_seconds
        seen = 0
        try:
            while not self._stop.is_set() and seen < self.max_datagrams:
                if time.monotonic() > deadline:
                    break
                for key, _ in sel.select(timeout=0.1):
                    try:
                        data, addr = key.fileobj.recvfrom(65535)
                    except OSError:
                        continue
                    seen += 1
                    drop = self._rng.random() < self.loss
                    if key.data == "vehicle":
                        self._vehicle = addr
                        self.to_client[drop] += 1
                        if not drop:
                            self._send(self._client_side, data, self.client)
                    else:
                        self.to_vehicle[drop] += 1
                        if not drop and self._vehicle is not None:
                            self._send(self._vehicle_side, data, self._vehicle)
        finally:
            sel.close()

    @staticmethod
    def _send(sock: socket.socket, data: bytes, addr) -> None:
        try:
            sock.sendto(data, addr)
        except OSError:
            pass  # e.g. the client is not listening yet: the datagram is lost.


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicle-port", type=int, required=True,
                    help="the port the autopilot sends to (14540 + instance)")
    ap.add_argument("--client-port", type=int, required=True,
                    help="the port the ground station listens on")
    ap.add_argument("--loss", type=float, default=0.2, help="fraction dropped each way")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-seconds", type=float, default=600.0)
    args = ap.parse_args(argv)
    proxy = LossyProxy(args.vehicle_port, args.client_port, args.loss, args.seed,
                       args.max_seconds)
    proxy.start()
    try:
        while proxy._thread is not None and proxy._thread.is_alive():
            proxy._thread.join(0.5)
    except KeyboardInterrupt:
        pass
    proxy.stop()
    print(json.dumps(proxy.stats()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
