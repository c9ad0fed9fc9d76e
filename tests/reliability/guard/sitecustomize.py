"""Loaded by every Python process of a guarded test run (PYTHONPATH): records each socket connect and bind
to $PASTEL_NET_LOG, and refuses any connection or name lookup that is not loopback."""

import os
import socket

_LOG = os.environ["PASTEL_NET_LOG"]
_LOOPBACK = ("127.", "::1", "localhost", "0:0:0:0:0:0:0:1")


def _record(kind: str, address) -> bool:
    host = address[0] if isinstance(address, tuple) else str(address)
    allowed = isinstance(host, str) and (host.startswith(_LOOPBACK) or host == "" and kind == "bind")
    if isinstance(address, (str, bytes)):  # a Unix socket path: local by nature
        allowed = True
    with open(_LOG, "a") as handle:
        handle.write(f"{os.getpid()} {kind} {address!r} {'ok' if allowed else 'REFUSED'}\n")
    return allowed


_connect, _connect_ex, _bind = socket.socket.connect, socket.socket.connect_ex, socket.socket.bind
_getaddrinfo = socket.getaddrinfo


def connect(self, address):
    if not _record("connect", address):
        raise ConnectionRefusedError(f"network access refused by the test guard: {address!r}")
    return _connect(self, address)


def connect_ex(self, address):
    if not _record("connect", address):
        return 111  # ECONNREFUSED
    return _connect_ex(self, address)


def bind(self, address):
    _record("bind", address)
    return _bind(self, address)


def getaddrinfo(host, *args, **kwargs):
    if host is not None and not _record("lookup", (host if isinstance(host, str) else host.decode(), 0)):
        raise socket.gaierror(socket.EAI_NONAME, f"name lookup refused by the test guard: {host!r}")
    return _getaddrinfo(host, *args, **kwargs)


socket.socket.connect, socket.socket.connect_ex, socket.socket.bind = connect, connect_ex, bind
socket.getaddrinfo = getaddrinfo
