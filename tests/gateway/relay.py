"""A man-in-the-middle serial relay for fault injection between two real pseudo-terminals.

The host opens :attr:`FaultyRelay.port` (the slave of a new pty pair); the relay thread opens
the device's pty slave and shuttles bytes both ways, and for every byte, with total probability
``rate``, applies one fault chosen uniformly among: drop it, send it twice, flip one random bit.
:class:`LateAnswerRelay` instead delivers one chosen answer late and loses one later request.
"""

from __future__ import annotations

import os
import random
import select
import threading
import tty
from collections.abc import Callable
from dataclasses import dataclass

from app.gateway.protocol import Packet, PacketParser


@dataclass
class FaultCounts:
    bytes: int = 0
    dropped: int = 0
    duplicated: int = 0
    flipped: int = 0


class FaultyRelay:
    def __init__(self, device_port: str, rate: float, seed: int = 0) -> None:
        self.rate = rate
        self.rng = random.Random(seed)
        self.counts = FaultCounts()
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._dev = os.open(device_port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self._dev)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="faulty-relay", daemon=True)

    def __enter__(self) -> FaultyRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave, self._dev):
            try:
                os.close(fd)
            except OSError:
                pass

    def mangle(self, data: bytes) -> bytes:
        out = bytearray()
        c = self.counts
        third = self.rate / 3
        for b in data:
            c.bytes += 1
            r = self.rng.random()
            if r >= self.rate:
                out.append(b)
            elif r < third:
                c.dropped += 1
            elif r < 2 * third:
                c.duplicated += 1
                out += bytes([b, b])
            else:
                c.flipped += 1
                out.append(b ^ (1 << self.rng.randrange(8)))
        return bytes(out)

    def _loop(self) -> None:
        peer = {self._master: self._dev, self._dev: self._master}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select(list(peer), [], [], 0.05)
            except (OSError, ValueError):
                return
            for fd in ready:
                try:
                    data = os.read(fd, 65536)
                except OSError:
                    continue
                out = self.mangle(data)
                if out:
                    try:
                        os.write(peer[fd], out)
                    except OSError:
                        pass


class LateAnswerRelay:
    """A packet-level man in the middle that makes one answer late, deterministically.

    The device's status to the first request matching ``hold`` is kept back and delivered just
    before the host's next request goes on (so the host has given up on it by then, as under
    load); the first request after that which matches ``drop`` is lost. Everything else passes
    unchanged and in order."""

    def __init__(
        self,
        device_port: str,
        hold: Callable[[Packet], bool],
        drop: Callable[[Packet], bool],
    ) -> None:
        self.hold, self.drop = hold, drop
        self.held: bytes | None = None
        self.dropped: list[Packet] = []
        self._holding = False  # the next status from the device is to be held
        self._done_hold = self._done_drop = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._dev = os.open(device_port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self._dev)
        self._from_host = PacketParser(max_length=65535)
        self._from_dev = PacketParser(max_length=65535)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="late-answer-relay", daemon=True)

    def __enter__(self) -> LateAnswerRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave, self._dev):
            try:
                os.close(fd)
            except OSError:
                pass

    def _host_packet(self, pkt: Packet) -> None:
        if self.held is not None:
            os.write(self._master, self.held)  # the late answer, just before the next request
            self.held = None
        elif self._done_hold and not self._done_drop and self.drop(pkt):
            self._done_drop = True
            self.dropped.append(pkt)
            return
        if not self._done_hold and self.hold(pkt):
            self._done_hold = self._holding = True
        os.write(self._dev, pkt.encode())

    def _device_packet(self, pkt: Packet) -> None:
        if self._holding:
            self._holding = False
            self.held = pkt.encode()
            return
        os.write(self._master, pkt.encode())

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master, self._dev], [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, 65536)
                    if fd == self._master:
                        for pkt in self._from_host.feed(data):
                            self._host_packet(pkt)
                    else:
                        for pkt in self._from_dev.feed(data):
                            self._device_packet(pkt)
            except (OSError, ValueError):
                return
