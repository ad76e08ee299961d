"""A browser study's participants on disk: pseudonyms, hashed link tokens, consent, progress, journals.

The study's state folder (``ppmp serve-teach --state``, default ``teach-state/STUDY``)::

    secret        32 random bytes (mode 0600): the key of the pseudonyms
    roster.json   per pseudonym: the SHA-256 of the link's token, the consent time, each phase done
    links.txt     (mode 0600) each participant's id and link, for the researcher to hand out: the only
                  place a token is written, never a log, a tag or a session file
    journal/      PSEUDONYM/CONDITION/PHASE.json: each phase's session as it grows (every finished
                  episode), so a server that dies loses nothing recorded
    server.lock   held while a server runs on the folder: two servers would both write it

A participant is known to the store only by their pseudonym, ``h`` and the first 12 hex digits of
HMAC-SHA256(secret, id): stable for a study, unlinkable to the id without the secret.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import hashlib
import hmac
import json
import os
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.human.session import Session

#: Random bytes of a link's token (secrets.token_urlsafe: 32 characters).
TOKEN_BYTES = 24


class RosterError(RuntimeError):
    """The state folder cannot be used (another server holds it, or it is not writable); one line."""


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` readable by its owner only, replacing it atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass
class Participant:
    """One participant as the server knows them (no id, no token)."""

    pseudonym: str
    """``h`` + 12 hex digits of HMAC-SHA256(secret, id): the participant in every tag and session."""
    index: int
    """Their place in the protocol file's list: their row of the Latin square."""
    token_sha256: str
    """SHA-256 of their link's token (the token itself is in links.txt only)."""
    consent: str | None = None
    """When they agreed to the consent text (ISO 8601, UTC)."""
    ended: str | None = None
    """How they ended the study before its end (esc), if they did."""
    phases: dict[str, dict[str, Any]] | None = None
    """Phase key (harness/human/protocol.py phase_key) -> how it ended: status, run_id, ended_by."""


class Roster:
    """The state folder of one study, held by one server (``open``; ``close`` lets it go)."""

    def __init__(self, root: Path, secret: bytes, participants: dict[str, Participant], lock_fd: int) -> None:
        self.root, self._secret, self.participants, self._lock_fd = root, secret, participants, lock_fd
        self._lock = threading.Lock()
        self.new_links: list[tuple[str, str]] = []
        """(id, link path) of the participants given a link by this ``open`` (links.txt has them all)."""

    @classmethod
    def open(cls, root: Path, ids: tuple[str, ...], base_url: str) -> Roster:
        """Open (or make) the folder for the participants ``ids``, giving a link to each who has none."""
        try:
            root.mkdir(parents=True, exist_ok=True)
            lock_fd = os.open(root / "server.lock", os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as exc:
            raise RosterError(f"cannot use the state folder {root}: {exc.strerror}") from None
        try:
            fcntl.flock(lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(lock_fd)
            raise RosterError(f"another ppmp serve-teach is running on the state folder {root}") from None
        secret_file = root / "secret"
        if not secret_file.exists():
            _write_private(secret_file, secrets.token_bytes(32))
        secret = secret_file.read_bytes()
        try:
            stored = json.loads((root / "roster.json").read_text()) if (root / "roster.json").exists() else {}
            participants = {p: Participant(**data) for p, data in stored.get("participants", {}).items()}
        except (ValueError, TypeError, AttributeError) as exc:
            os.close(lock_fd)
            raise RosterError(f"{root / 'roster.json'}: not a roster ({type(exc).__name__}: {exc}); expected the "
                              "file ppmp serve-teach writes") from None
        roster = cls(root, secret, participants, lock_fd)
        lines = []
        for index, pid in enumerate(ids):
            pseudonym = roster.pseudonym(pid)
            if pseudonym in participants:
                continue
            token = secrets.token_urlsafe(TOKEN_BYTES)
            participants[pseudonym] = Participant(pseudonym, index, token_hash(token), phases={})
            path = f"/p/{pseudonym}/{token}"
            roster.new_links.append((pid, path))
            lines.append(f"{pid}\t{base_url}{path}\n")
        if lines:
            links = root / "links.txt"
            fd = os.open(links, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
            with os.fdopen(fd, "a") as f:
                f.writelines(lines)
        roster.save()
        return roster

    def close(self) -> None:
        os.close(self._lock_fd)

    def pseudonym(self, participant_id: str) -> str:
        return "h" + hmac.new(self._secret, participant_id.encode(), hashlib.sha256).hexdigest()[:12]

    def check(self, pseudonym: str, token: str) -> Participant | None:
        """The participant if ``token`` is the one of ``pseudonym``'s link, else None (either wrong)."""
        found = self.participants.get(pseudonym)
        wanted = found.token_sha256 if found is not None else "0" * 64
        ok = hmac.compare_digest(token_hash(token), wanted)  # compared even for an unknown pseudonym
        return found if ok and found is not None else None

    def save(self) -> None:
        data = {"participants": {p: vars(x) for p, x in self.participants.items()}}
        _write_private(self.root / "roster.json", json.dumps(data, indent=1).encode())

    def consent(self, pseudonym: str) -> None:
        with self._lock:
            p = self.participants[pseudonym]
            p.consent = p.consent or dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
            self.save()

    def mark(self, pseudonym: str, key: str, **how: Any) -> None:
        """Phase ``key`` of the participant is over (``how``: status, run_id, ended_by)."""
        with self._lock:
            p = self.participants[pseudonym]
            p.phases = {**(p.phases or {}), key: how}
            self.save()

    def end(self, pseudonym: str, reason: str) -> None:
        with self._lock:
            self.participants[pseudonym].ended = reason
            self.save()

    def done(self, pseudonym: str) -> dict[str, dict[str, Any]]:
        return dict(self.participants[pseudonym].phases or {})

    # -- journals --

    def journal_path(self, pseudonym: str, key: str) -> Path:
        return self.root / "journal" / pseudonym / f"{key}.json"

    def write_journal(self, pseudonym: str, key: str, session: Session) -> None:
        path = self.journal_path(pseudonym, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_private(path, session.to_json().encode())

    def open_journals(self) -> list[tuple[str, str, Session]]:
        """(pseudonym, phase key, session) of every journal whose phase is not marked done: the phases a
        server was in when it stopped without ending them."""
        out = []
        for pseudonym, p in self.participants.items():
            folder = self.root / "journal" / pseudonym
            for path in sorted(folder.rglob("*.json")) if folder.is_dir() else []:
                key = path.relative_to(folder).with_suffix("").as_posix()
                if key not in (p.phases or {}):
                    try:
                        out.append((pseudonym, key, Session.load(path)))
                    except ValueError as exc:
                        raise RosterError(f"{path}: {exc}") from None
        return out
