"""The only module that imports zenoh: session configuration and a small, typed facade.

Defaults follow DESIGN.md: peer mode, endpoints pinned to what the caller gives (tcp on
127.0.0.1 by default), multicast scouting off so nothing leaves loopback unasked. Commands are
sent with congestion control BLOCK (never dropped) and express (not batched); telemetry with
DROP, so a slow coordinator loses old samples instead of stalling the robots.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterable
from typing import Any

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
JSON = zenoh.Encoding.APPLICATION_JSON  # every payload of the contract is JSON, and says so


def make_config(
    *,
    mode: str = "peer",
    listen: Iterable[str] = (),
    connect: Iterable[str] = (),
    user: str | None = None,
    password: str | None = None,
    dictionary_file: str | None = None,
    access_control: dict[str, Any] | None = None,
    tls: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh Config with explicit endpoints, multicast scouting off, optional usrpwd auth,
    access control and TLS (``tls``: keys of ``transport/link/tls``, e.g. certificates)."""
    if mode not in ("peer", "router", "client"):
        raise ValueError(f"zenoh mode must be peer, router or client, not {mode!r}")
    cfg = zenoh.Config()
    ins = cfg.insert_json5
    ins("mode", json.dumps(mode))
    ins("listen/endpoints", json.dumps(list(listen)))
    ins("connect/endpoints", json.dumps(list(connect)))
    ins("scouting/multicast/enabled", "false")
    if user is not None:
        ins("transport/auth/usrpwd/user", json.dumps(user))
        ins("transport/auth/usrpwd/password", json.dumps(password or ""))
    if dictionary_file is not None:
        ins("transport/auth/usrpwd/dictionary_file", json.dumps(str(dictionary_file)))
    if access_control is not None:
        ins("access_control", json.dumps(access_control))
    for key, value in (tls or {}).items():
        ins(f"transport/link/tls/{key}", json.dumps(value))
    for key, value in (overrides or {}).items():
        ins(key, json.dumps(value))
    return cfg


class Transport:
    """One zenoh session and the entities declared on it (closed together)."""

    def __init__(self, config: zenoh.Config) -> None:
        self.session = zenoh.open(config)
        self._entities: list[Any] = []

    def close(self) -> None:
        for ent in reversed(self._entities):
            with contextlib.suppress(Exception):  # already gone with a closed session
                ent.undeclare()
        self._entities.clear()
        if not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def peers(self) -> list[str]:
        info = self.session.info
        return [str(z) for z in info.peers_zid()] + [str(z) for z in info.routers_zid()]

    def subscribe(self, key: str, on_sample: Callable[[str, bytes], None]) -> None:
        """Call ``on_sample(key, payload)`` from zenoh's thread for every sample on ``key``."""

        def cb(sample: zenoh.Sample) -> None:
            on_sample(str(sample.key_expr), sample.payload.to_bytes())

        self._entities.append(self.session.declare_subscriber(key, cb))

    def channel(self, key: str, capacity: int = 65536) -> Callable[[], tuple[str, bytes] | None]:
        """Subscribe through a bounded FIFO filled on zenoh's side, without taking the GIL per
        sample; return a non-blocking ``poll() -> (key, payload) | None``. A full FIFO pushes
        back on the network instead of dropping."""
        sub = self.session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))
        self._entities.append(sub)
        try_recv = sub.handler.try_recv

        def poll() -> tuple[str, bytes] | None:
            s = try_recv()
            return None if s is None else (str(s.key_expr), s.payload.to_bytes())

        return poll

    def put(self, key: str, payload: bytes, *, command: bool = False) -> None:
        if command:
            self.session.put(
                key,
                payload,
                encoding=JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
            )
        else:
            self.session.put(
                key, payload, encoding=JSON, congestion_control=zenoh.CongestionControl.DROP
            )

    def publisher(self, key: str, *, command: bool = False) -> Callable[[bytes], None]:
        """A declared publisher (cheaper per put than session.put) as a plain callable."""
        if command:
            pub = self.session.declare_publisher(
                key,
                encoding=JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
            )
        else:
            pub = self.session.declare_publisher(
                key, encoding=JSON, congestion_control=zenoh.CongestionControl.DROP
            )
        self._entities.append(pub)
        return pub.put

    def queryable(self, key: str, answer: Callable[[str], bytes]) -> None:
        """Reply to every query on ``key`` with ``answer(parameters)`` (JSON bytes), on the
        concrete ``key`` itself, not on the (possibly wildcard) key of the query."""

        def cb(query: zenoh.Query) -> None:
            try:
                query.reply(key, answer(str(query.parameters)), encoding=JSON)
            except Exception as exc:  # a failing snapshot must not kill zenoh's thread
                query.reply_err(str(exc).encode())

        self._entities.append(self.session.declare_queryable(key, cb))

    def replies(self, selector: str, timeout_s: float = 2.0) -> list[tuple[str, bytes]]:
        """(key, payload) of every reply to ``selector`` (``key?params``), unconsolidated: two
        queryables answering on one key (two coordinators of one shard) both show up."""
        out = []
        for reply in self.session.get(
            selector,
            timeout=timeout_s,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
        ):
            if reply.ok is not None:
                out.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
        return out

    @property
    def zid(self) -> str:
        return str(self.session.info.zid())

    def get(self, key: str, timeout_s: float = 2.0) -> list[bytes]:
        out = []
        for reply in self.session.get(key, timeout=timeout_s):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def token(self, key: str) -> zenoh.LivelinessToken:
        tok = self.session.liveliness().declare_token(key)
        self._entities.append(tok)
        return tok

    def drop_token(self, tok: zenoh.LivelinessToken) -> None:
        tok.undeclare()
        if tok in self._entities:
            self._entities.remove(tok)

    def watch_liveliness(self, key: str, on_change: Callable[[str, bool], None]) -> None:
        """``on_change(key, alive)`` for tokens matching ``key``, current ones included."""

        def cb(sample: zenoh.Sample) -> None:
            on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self._entities.append(self.session.liveliness().declare_subscriber(key, cb, history=True))
