"""A lossy UDP proxy on 127.0.0.1 for link tests: drops, duplicates and reorders datagrams, and
can be as slow as a serial radio."""

from __future__ import annotations

import asyncio
import random
from dataclasses import dataclass, field


@dataclass
class LossyUdpProxy:
    """Listens on ``listen_port`` for the client, forwards to ``server_port``, and back.

    Each datagram, either way, is dropped with probability ``drop``, else sent once, twice with
    probability ``duplicate``, and held back a random ``0..reorder_s`` with probability
    ``reorder`` (so later datagrams overtake it). Deterministic decisions for a given ``seed``.
    With ``baud``, each direction is also a serial line (8N1): a datagram occupies it for
    ``bytes × 10 / baud`` seconds before it is delivered.
    """

    listen_port: int
    server_port: int
    drop: float = 0.3
    duplicate: float = 0.05
    reorder: float = 0.2
    reorder_s: float = 0.03
    seed: int = 1
    baud: float | None = None
    counts: dict[str, int] = field(default_factory=lambda: {"in": 0, "dropped": 0,
                                                            "duplicated": 0, "delayed": 0})

    async def __aenter__(self) -> LossyUdpProxy:
        loop = asyncio.get_running_loop()
        self._rng = random.Random(self.seed)
        self._client: tuple[str, int] | None = None
        self._pending: list[asyncio.TimerHandle] = []
        self._free_at: dict[int, float] = {}  # per direction (its transport): line busy until
        proxy = self

        class Front(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                proxy._client = addr
                proxy._forward(data, proxy._back, ("127.0.0.1", proxy.server_port))

        class Back(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                if proxy._client is not None:
                    proxy._forward(data, proxy._front, proxy._client)

        self._front, _ = await loop.create_datagram_endpoint(
            Front, local_addr=("127.0.0.1", self.listen_port))
        self._back, _ = await loop.create_datagram_endpoint(Back, local_addr=("127.0.0.1", 0))
        return self

    async def __aexit__(self, *exc: object) -> None:
        for h in self._pending:
            h.cancel()
        self._front.close()
        self._back.close()

    def _forward(self, data: bytes, transport: asyncio.DatagramTransport,
                 addr: tuple[str, int]) -> None:
        self.counts["in"] += 1
        if self._rng.random() < self.drop:
            self.counts["dropped"] += 1
            return
        copies = 2 if self._rng.random() < self.duplicate else 1
        self.counts["duplicated"] += copies - 1
        loop = asyncio.get_running_loop()
        for _ in range(copies):
            delay_s = self._on_the_line_s(transport, len(data), loop.time())
            if self._rng.random() < self.reorder:
                self.counts["delayed"] += 1
                delay_s += self._rng.random() * self.reorder_s
            if delay_s > 0.0:
                self._pending = [h for h in self._pending if h.when() > loop.time()]
                self._pending.append(loop.call_later(delay_s, transport.sendto, data, addr))
            else:
                transport.sendto(data, addr)

    def _on_the_line_s(self, transport: asyncio.DatagramTransport, size: int,
                       now: float) -> float:
        """How long until a datagram of ``size`` bytes, queued now, has crossed the line."""
        if self.baud is None:
            return 0.0
        free = max(now, self._free_at.get(id(transport), 0.0)) + size * 10.0 / self.baud
        self._free_at[id(transport)] = free
        return free - now
