"""Which addresses a test's servers listen on, read from Linux's /proc: every server a test starts must listen
on loopback only (127.0.0.1), never on the machine's network address."""

from __future__ import annotations

import ipaddress
import os
import sys
from collections.abc import Iterable
from pathlib import Path

import pytest

PROC = Path("/proc")

#: The TCP state /proc/net/tcp calls LISTEN.
LISTEN = "0A"

needs_proc = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads listening sockets from /proc")


def _address(hex_address: str) -> str:
    """/proc/net/tcp's ``0100007F`` (IPv4) or 32-digit IPv6, each 32-bit word in host byte order, as text."""
    raw = bytes.fromhex(hex_address)
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.ip_address(words))


def _listening_by_inode() -> dict[str, tuple[str, int]]:
    """Socket inode -> (address, port) of every TCP socket on this machine that listens."""
    found = {}
    for table in ("tcp", "tcp6"):
        path = PROC / "net" / table
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == LISTEN:
                host, port = local.split(":")
                found[inode] = (_address(host), int(port, 16))
    return found


def descendants(pid: int) -> set[int]:
    """``pid`` and every live process below it."""
    children: dict[int, list[int]] = {}
    for entry in PROC.iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        if p not in found:
            found.add(p)
            todo.extend(children.get(p, []))
    return found


def listening(pids: Iterable[int]) -> set[tuple[str, int]]:
    """(address, port) of each TCP socket that one of ``pids`` listens on."""
    by_inode = _listening_by_inode()
    found = set()
    for pid in pids:
        try:
            fds = list((PROC / str(pid) / "fd").iterdir())
        except OSError:  # gone, or not ours to read
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inode = target[len("socket:["):-1]
                if inode in by_inode:
                    found.add(by_inode[inode])
    return found


def is_loopback(address: str) -> bool:
    """127.0.0.0/8 or ::1, also as an IPv4-mapped IPv6 address (``::ffff:127.0.0.1``)."""
    ip = ipaddress.ip_address(address)
    mapped = getattr(ip, "ipv4_mapped", None)
    return (mapped or ip).is_loopback


def not_loopback(addresses: Iterable[tuple[str, int]]) -> list[tuple[str, int]]:
    """The addresses among ``addresses`` that another machine could reach (0.0.0.0 and :: included)."""
    return sorted(a for a in addresses if not is_loopback(a[0]))
