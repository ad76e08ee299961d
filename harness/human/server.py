"""The study's ASGI app (``ppmp serve-teach``): a page and a websocket per participant, a worker thread each.

Routes: ``/p/PSEUDONYM/TOKEN`` the participant's page (403 unless the token is that participant's),
``/ws/PSEUDONYM/TOKEN`` its websocket (refused with 403 alike), ``/healthz``. The websocket protocol
(JSON text one way and the other, frames binary; harness/human/channel.py checks each message)::

    server -> page   hello {study, consent: text or null once agreed}   status {the window's panel}
                     binary: 4-byte frame id + PNG    ping {id}   rtt {rtt}   error {message}   done {message}
    page -> server   consent   key {code, down, seq, frame, t, shown}   pong {id}   blur

Each participant's session runs in a thread of its own (``_work``), through harness/human/teach.py's
``run_session`` as a window session does. Threads, not processes: a step's work is a small network's update
in torch kernels (which release the GIL) at a human pace of tens of steps a second, the learner depends on
no scheduling (its own generators, one torch thread: harness/threads.py), and one process holds one store
client and starts no interpreter (nor torch) per participant. Frames are rendered one at a time
(harness/human/teacher.py: RENDER_LOCK), as pygame is not thread-safe.

Nothing secret is logged: uvicorn's access log (request paths hold tokens) is off, and this module logs
pseudonyms only.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from functools import partial
from importlib import resources
from pathlib import Path
from typing import Any

import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from harness import names
from harness.human.channel import BrowserDisplay, BrowserTeacher, Connection, MessageError, parse_message
from harness.human.controls import KeyControls
from harness.human.protocol import StudyCondition, StudyProtocol, phase_key
from harness.human.roster import Participant, Roster
from harness.human.session import Session
from harness.human.teach import ENDS_SESSION, SESSION_ARTIFACT, Phase, env_keymap, run_session
from harness.tracking import MlflowTracker

log = logging.getLogger(__name__)

#: Seconds between pings (each measures the round trip).
PING_SECONDS = 1.0
#: Pings remembered while their pong is awaited.
PINGS_KEPT = 16
#: The largest message a page may send (a key event is about 120 bytes).
MAX_MESSAGE = 64 * 1024
#: Response headers of every page: no caching of a link's page, no Referer carrying the token away, nothing
#: loaded from elsewhere.
PAGE_HEADERS = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY",
                "Content-Security-Policy": "default-src 'none'; script-src 'unsafe-inline'; "
                                           "style-src 'unsafe-inline'; img-src blob:; connect-src 'self'"}
FORBIDDEN = "forbidden: this is not a valid participant link\n"
#: The participant's page (harness/human/page.html): consent, then the frame, the panel and the keys.
PAGE = resources.files("harness.human").joinpath("page.html").read_text()


@dataclass
class Slot:
    """One participant on this server: their display (kept across pages and phases) and worker."""

    participant: Participant
    display: BrowserDisplay
    worker: threading.Thread | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    failed: str | None = None
    """What stopped the worker if it raised (one line; the traceback is in the server's log)."""


class StudyServer:
    """One study: its protocol, its state folder, its store, and the app that serves it (``app``)."""

    def __init__(self, protocol: StudyProtocol, state: Path, tracking_uri: str | None, base_url: str) -> None:
        self.protocol = protocol
        self.roster = Roster.open(Path(state), protocol.participants, base_url)
        self.tracker = MlflowTracker(tracking_uri, protocol.experiment)
        taking_part = {self.roster.pseudonym(i) for i in protocol.participants}  # not those taken off the file
        self.slots = {p.pseudonym: Slot(p, BrowserDisplay(protocol.resume_seconds))
                      for p in self.roster.participants.values() if p.pseudonym in taking_part}
        self.recovered = self.recover()
        self.app = Starlette(routes=[
            Route("/", self.index), Route("/healthz", self.health),
            Route("/p/{pid}/{token}", self.page), WebSocketRoute("/ws/{pid}/{token}", self.websocket),
        ], lifespan=self._lifespan)

    # -- state ---------------------------------------------------------------------------------------

    def recover(self) -> list[str]:
        """End the phases a previous server was in when it stopped: each run KILLED (tag aborted
        server_stopped) with its journal as session.json, its finished episodes kept. Returns their keys."""
        ended = []
        for pseudonym, key, session in self.roster.open_journals():
            session.ended_by = "server_stopped"
            if session.run_id:
                client = self.tracker.client
                client.log_text(session.run_id, session.to_json(), SESSION_ARTIFACT)
                client.set_tag(session.run_id, names.ENDED_BY, "server_stopped")
                client.set_tag(session.run_id, names.ABORTED, "server_stopped")
                client.set_tag(session.run_id, names.EPISODES_FINISHED, str(session.episodes_finished))
                if client.get_run(session.run_id).info.status == "RUNNING":
                    client.set_terminated(session.run_id, "KILLED")
            self.roster.write_journal(pseudonym, key, session)
            self.roster.mark(pseudonym, key, status="KILLED" if session.run_id else "untracked",
                             run_id=session.run_id, ended_by="server_stopped")
            ended.append(f"{pseudonym}/{key}")
        return ended

    def slot(self, pid: str, token: str) -> Slot | None:
        """The participant's slot if ``token`` is theirs (another's token, or another's id: None)."""
        participant = self.roster.check(pid, token)
        return self.slots.get(participant.pseudonym) if participant is not None else None

    def remaining(self, slot: Slot) -> list[tuple[int, StudyCondition, list[Phase]]]:
        """The participant's conditions still to teach, in their order: (position, condition, phases left)."""
        p = slot.participant
        if p.ended:
            return []
        done = self.roster.done(p.pseudonym)
        out = []
        for position, condition in enumerate(self.protocol.order(p.index), 1):
            left = [ph for ph in self.protocol.phases(condition) if phase_key(condition, ph) not in done]
            if left:
                out.append((position, condition, left))
        return out

    # -- the worker ----------------------------------------------------------------------------------

    def start(self, slot: Slot) -> bool:
        """Start the participant's worker unless it runs or nothing is left; whether one runs now."""
        with slot.lock:
            if slot.worker is not None and slot.worker.is_alive():
                return True
            if not self.remaining(slot) or slot.display.stopping.is_set():
                return False
            slot.failed = None
            slot.worker = threading.Thread(target=self._work, args=(slot,), daemon=True,
                                           name=f"teach-{slot.participant.pseudonym}")
            slot.worker.start()
            return True

    def _work(self, slot: Slot) -> None:
        p, display = slot.participant, slot.display
        try:
            while self._teach(slot) == "dropout" and display.connected and self.remaining(slot):
                pass  # the page came back as the dropout ended its run: go on with the next, as a new worker would
        except Exception as exc:
            slot.failed = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            log.exception("the session of %s failed", p.pseudonym)
            display.message({"type": "error", "message": f"the session stopped on an error ({slot.failed}); "
                             "the researcher has its details"})
            return
        if not self.remaining(slot):
            display.message({"type": "done", "message": self._done_text(slot)})

    def _teach(self, slot: Slot) -> str | None:
        """Run the participant's remaining phases until they are done or one ends the session; how it ended."""
        p, display = slot.participant, slot.display
        for position, condition, phases in self.remaining(slot):
            if display.stopping.is_set():
                return "server_stopped"
            controls = KeyControls(env_keymap(condition.config.env_id), fps=condition.fps)
            tags = {names.STUDY: self.protocol.study, names.CONDITION: condition.name,
                    names.CONDITION_POSITION: str(position)}
            outcomes = run_session(condition.config, p.pseudonym, phases, display, controls, self.tracker,
                                   protocol=self.protocol.protocol, teacher_cls=BrowserTeacher, tags=tags,
                                   journal=partial(self._journal, p.pseudonym, condition))
            for o in outcomes:
                self.roster.mark(p.pseudonym, phase_key(condition, o.phase), status=o.status or "untracked",
                                 run_id=o.run_id, ended_by=o.result.ended_by)
            ended_by = outcomes[-1].result.ended_by if outcomes else None
            if ended_by in ("esc", "closed"):
                self.roster.end(p.pseudonym, ended_by)
            if ended_by in ENDS_SESSION:
                log.info("session of %s ended (%s)", p.pseudonym, ended_by)
                return ended_by
        return None

    def _journal(self, pseudonym: str, condition: StudyCondition, phase: Phase, session: Session) -> None:
        self.roster.write_journal(pseudonym, phase_key(condition, phase), session)

    def _done_text(self, slot: Slot) -> str:
        if slot.participant.ended:
            return "You ended the session; what you taught until then is kept. You can close this page."
        return "You have taught every condition of this study. You can close this page."

    def stop(self, timeout: float = 30.0) -> None:
        """End every running session at its next step (server_stopped: KILLED, nothing recorded lost)."""
        for slot in self.slots.values():
            slot.display.stopping.set()
        for slot in self.slots.values():
            if slot.worker is not None:
                slot.worker.join(timeout)

    @asynccontextmanager
    async def _lifespan(self, app: Starlette):
        yield
        await asyncio.get_running_loop().run_in_executor(None, self.stop)

    # -- HTTP ----------------------------------------------------------------------------------------

    async def index(self, request: Request) -> Response:
        return PlainTextResponse(f"ppmp teaching study {self.protocol.study!r}: open the link you were given.\n",
                                 headers=PAGE_HEADERS)

    async def health(self, request: Request) -> Response:
        return PlainTextResponse("ok\n")

    async def page(self, request: Request) -> Response:
        if self.slot(request.path_params["pid"], request.path_params["token"]) is None:
            return PlainTextResponse(FORBIDDEN, status_code=403, headers=PAGE_HEADERS)
        return HTMLResponse(PAGE, headers=PAGE_HEADERS)

    # -- the websocket -------------------------------------------------------------------------------

    async def websocket(self, ws: WebSocket) -> None:
        slot = self.slot(ws.path_params["pid"], ws.path_params["token"])
        if slot is None:
            await _deny(ws)
            return
        await ws.accept()
        pseudonym = slot.participant.pseudonym
        log.info("participant %s connected", pseudonym)
        conn = Connection(asyncio.get_running_loop())
        consented = slot.participant.consent is not None
        conn.put_message(json.dumps({"type": "hello", "study": self.protocol.study,
                                     "consent": None if consented else self.protocol.consent}))
        slot.display.attach(conn)
        if consented and not self.start(slot):
            conn.put_message(json.dumps({"type": "done", "message": self._done_text(slot)}))
        pings: dict[int, int] = {}
        tasks = [asyncio.create_task(_send(ws, conn)), asyncio.create_task(_ping(conn, pings))]
        try:
            while True:
                message = await ws.receive()
                stamp = time.monotonic_ns()
                if message["type"] == "websocket.disconnect":
                    break
                try:
                    self._handle(slot, conn, pings, parse_message(message.get("text")), stamp)
                except MessageError as exc:
                    conn.put_message(json.dumps({"type": "error", "message": str(exc)}))
        except WebSocketDisconnect:
            pass
        finally:
            slot.display.detach(conn)
            for task in tasks:
                task.cancel()
            log.info("participant %s disconnected", pseudonym)

    def _handle(self, slot: Slot, conn: Connection, pings: dict[int, int], msg: dict[str, Any], stamp: int) -> None:
        kind = msg["type"]
        if kind == "pong":
            sent = pings.pop(msg["id"], None)
            if sent is None:
                raise MessageError(f"pong message: id: no ping {msg['id']} is awaiting its pong")
            slot.display.rtt = rtt = (stamp - sent) / 1e9
            conn.put_message(json.dumps({"type": "rtt", "rtt": rtt}))
        elif kind == "consent":
            self.roster.consent(slot.participant.pseudonym)
            if not self.start(slot):
                conn.put_message(json.dumps({"type": "done", "message": self._done_text(slot)}))
        elif slot.worker is None or not slot.worker.is_alive():
            raise MessageError(f"{kind} message: no session is running (agree to the consent text first, or the "
                               "study is over); expected consent")
        else:
            slot.display.receive(msg, stamp)


async def _deny(ws: WebSocket) -> None:
    """Refuse a websocket with HTTP 403 (before it is accepted)."""
    if "websocket.http.response" in ws.scope.get("extensions", {}):
        await ws.send_denial_response(PlainTextResponse(FORBIDDEN, status_code=403))
    else:  # a server without the denial extension answers 403 to a close before accept
        await ws.close(code=1008)


async def _send(ws: WebSocket, conn: Connection) -> None:
    """Send what the connection holds as it comes; a slow client slows only this task."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
        while True:
            await conn.wake.wait()
            conn.wake.clear()
            if conn.closing is not None:
                await ws.send_text(json.dumps({"type": "closed", "message": conn.closing}))
                await ws.close(code=4000)
                return
            for item in conn.batch():
                if isinstance(item, bytes):
                    await ws.send_bytes(item)
                else:
                    await ws.send_text(item)


async def _ping(conn: Connection, pings: dict[int, int]) -> None:
    n = 0
    while True:
        pings[n] = time.monotonic_ns()
        while len(pings) > PINGS_KEPT:
            del pings[next(iter(pings))]
        conn.put_message(json.dumps({"type": "ping", "id": n}))
        n += 1
        await asyncio.sleep(PING_SECONDS)


# -- serving -------------------------------------------------------------------------------------------

class RedactTokens(logging.Filter):
    """Takes the token out of any participant path a log record holds (uvicorn's lines name request paths)."""

    PATH = re.compile(r"(/(?:p|ws)/[^/\s\"']+/)[^/\s\"'?#]+")

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        redacted = self.PATH.sub(r"\1<token>", text)
        if redacted != text:
            record.msg, record.args = redacted, ()
        return True


def uvicorn_config(app: Any, host: str, port: int) -> uvicorn.Config:
    """uvicorn as the study serves: no access log (paths hold tokens; its other loggers' lines are redacted),
    small messages, the app's lifespan (its shutdown ends the sessions)."""
    config = uvicorn.Config(app, host=host, port=port, access_log=False, log_level="warning", lifespan="on",
                            ws_max_size=MAX_MESSAGE, ws_ping_interval=None)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactTokens) for f in logger.filters):
            logger.addFilter(RedactTokens())
    return config


@contextlib.contextmanager
def serve_in_thread(app: Any, host: str = "127.0.0.1", port: int = 0,
                    timeout: float = 30.0) -> Iterator[tuple[uvicorn.Server, tuple[str, int]]]:
    """Serve ``app`` from a background thread (tests, the load benchmark); yields the server and the address
    it bound (port 0: a free one). Stopped on exit, lifespan shutdown included."""
    server = uvicorn.Server(uvicorn_config(app, host, port))
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True, name="uvicorn")
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the teaching server did not start")
        time.sleep(0.02)
    try:
        yield server, sock.getsockname()[:2]
    finally:
        server.should_exit = True
        thread.join(timeout)
        sock.close()
