"""Teaching from a browser: the study server (harness/human/server.py) with real parts.

The websocket protocol through Starlette's TestClient (a participant scripted message by message); a real
headless Chromium (Playwright driving Debian's chromium) on a real uvicorn server bound to 127.0.0.1;
the recorded session replayed to the live run's learner bit for bit; 403 for another's link; a malformed
message answered in one line while the session goes on; a reload resumed where it paused, a dropout
aborted with its episodes kept, a server killed mid-run recovered; the protocol file's errors; the Latin
square; the session format's versions; latencies and the delay they fit.
"""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # gymnasium's renderers init pygame: no display needed
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import asyncio
import json
import logging
import signal
import socket
import struct
import subprocess
import sys
import time
import urllib.request
from itertools import pairwise
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from mlflow.tracking import MlflowClient
from starlette.testclient import TestClient, WebSocketDenialResponse

from harness.checkpoint import read_checkpoint
from harness.config import RunConfig
from harness.human.calibration import fit_delay, fit_steps
from harness.human.channel import BrowserDisplay, Connection, parse_message
from harness.human.controls import KeyControls
from harness.human.feedback_stats import StepTrace, latencies
from harness.human.keymap import keymap_for
from harness.human.playback import ReplayTeacher
from harness.human.protocol import latin_square, load_protocol
from harness.human.server import RedactTokens, StudyServer, serve_in_thread
from harness.human.session import FeedbackEvent, KeyInput, Session, config_to_dict
from harness.human.teach import human_config, replay_session
from harness.human.window import View
from harness.loop import train
from tests.conftest import ROOT, TINY, run_main
from tests.sockets import descendants, listening, needs_proc, not_loopback

PENDULUM = "Pendulum-v1"
CONSENT = "You agree to teach a learning agent; your key presses are recorded under a pseudonym."


class _Drawn(gym.Env):
    """A renderable continuous-action env with no oracle (the paper protocol cannot demonstrate on it)."""

    metadata = {"render_modes": ["rgb_array"]}
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, render_mode=None):
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, False, False, {}


gym.register("WebTestDrawn-v0", entry_point=_Drawn, max_episode_steps=10)


def write_protocol(folder: Path, **over: Any) -> Path:
    """A small study: two participants, one Pendulum condition, one recorded run of two short episodes."""
    data: dict[str, Any] = {
        "study": "web", "participants": ["alice", "bob"],
        "conditions": [{"agent": "ppmp", "env": PENDULUM, "episodes": 2, "max_episode_steps": 12, "eval_every": 0,
                        "fps": 50, "agent_overrides": dict(TINY)}],
        "protocol": "none", "runs": 1, "consent": CONSENT, "resume_seconds": 30}
    data.update(over)
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture
def study(tmp_path, store):
    """``study(**protocol keys)``: a StudyServer on a real store in tmp_path (state in tmp_path/state)."""
    made: list[StudyServer] = []

    def make(**over: Any) -> StudyServer:
        server = StudyServer(load_protocol(write_protocol(tmp_path, **over)), tmp_path / "state", store,
                             "http://testserver")
        made.append(server)
        return server

    yield make
    for server in made:
        server.stop()
        server.roster.close()


def links(server: StudyServer) -> dict[str, str]:
    """Participant id -> link path, as links.txt gives them to the researcher."""
    lines = (server.roster.root / "links.txt").read_text().splitlines()
    return {pid: url.removeprefix("http://testserver") for pid, url in (line.split("\t") for line in lines)}


def ws_path(link: str) -> str:
    return link.replace("/p/", "/ws/", 1)


class Page:
    """A participant's page, scripted: answers pings, keeps the frames and statuses, sends keys as the page does."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.hello: dict | None = None
        self.frames: dict[int, bytes] = {}
        self.statuses: list[dict] = []
        self.errors: list[str] = []
        self.done: str | None = None
        self.shown, self.shown_at, self.seq = -1, None, 0
        self.sent: list[dict] = []

    @property
    def status(self) -> dict:
        return self.statuses[-1] if self.statuses else {}

    def step_of(self, frame: int) -> tuple[int, int]:
        """(episode, step) a frame showed, from the status sent with it."""
        return next((s["episode"], s["step"]) for s in self.statuses if s["frame"] == frame)

    def pump(self) -> None:
        msg = self.ws.receive()
        if msg["type"] == "websocket.close":
            raise AssertionError(f"the server closed the websocket: {msg}")
        if msg.get("bytes") is not None:
            (frame,) = struct.unpack(">I", msg["bytes"][:4])
            self.frames[frame] = msg["bytes"][4:]
            self.shown, self.shown_at = frame, time.monotonic() * 1000
            return
        data = json.loads(msg["text"])
        kind = data["type"]
        if kind == "ping":
            self.ws.send_text(json.dumps({"type": "pong", "id": data["id"]}))
        elif kind == "hello":
            self.hello = data
        elif kind == "status":
            self.statuses.append(data)
        elif kind == "error":
            self.errors.append(data["message"])
        elif kind == "done":
            self.done = data["message"]

    def until(self, what: str, cond, timeout: float = 60.0) -> None:
        """Read messages until ``cond()``; pings every second keep the reads from blocking for long."""
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"{what}: not within {timeout}s; last status {self.status}")
            self.pump()

    def send(self, msg: dict) -> None:
        self.ws.send_text(json.dumps(msg))

    def key(self, code: str, down: bool) -> None:
        msg = {"type": "key", "code": code, "down": down, "seq": self.seq, "frame": self.shown,
               "t": time.monotonic() * 1000, "shown": self.shown_at}
        self.seq += 1
        self.sent.append(msg)
        self.send(msg)

    def press(self, code: str) -> None:
        self.key(code, True)
        self.key(code, False)

    def step_at_least(self, n: int, episode: int = 1) -> None:
        self.until(f"episode {episode} step {n}",
                   lambda: (self.status.get("episode", 0), self.status.get("step", -1)) >= (episode, n)
                   and not self.status.get("paused"))


def recorded_run(store: str, experiment: str = "human"):
    client = MlflowClient(store)
    exp = client.get_experiment_by_name(experiment)
    return client, client.search_runs([exp.experiment_id], "tags.session_source = 'browser'")


def session_of(client: MlflowClient, run_id: str, tmp: Path) -> Session:
    return Session.load(Path(client.download_artifacts(run_id, "session.json", str(tmp))))


def same_learner(a: Any, b: Any) -> bool:
    """Two state dicts (nested dicts of tensors and numbers) equal bit for bit."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same_learner(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(map(same_learner, a, b))
    return bool(a == b)


def assert_replays_bit_for_bit(client: MlflowClient, run: Any, session: Session, tmp: Path) -> None:
    """``ppmp teach --replay``'s replay of a recorded run gives its returns and its final learner, bit for bit."""
    replayed, _ = replay_session(session, None)
    assert replayed.train_returns == session.returns and len(session.returns) == 2
    history = sorted(client.get_metric_history(run.info.run_id, "train/return"), key=lambda m: m.step)
    assert [m.value for m in history] == session.returns
    live = read_checkpoint(Path(client.download_artifacts(run.info.run_id, "checkpoint.pt", str(tmp))))
    assert same_learner(live.state, replayed.agent.state_dict(include_optimizers=False))
    unfed = replay_session(Session("x", session.config, 1, [], session.returns), None)[0]
    assert not same_learner(live.state, unfed.agent.state_dict(include_optimizers=False))  # the keys mattered


# -- the websocket protocol (Starlette's TestClient) --------------------------------------------------

def test_only_the_participants_own_link_opens_their_session(study):
    server = study()
    link = links(server)
    alice, bob = link["alice"], link["bob"]
    (_, _, a_pid, a_token), (_, _, b_pid, b_token) = alice.split("/"), bob.split("/")
    with TestClient(server.app) as client:
        page = client.get(alice)
        assert page.status_code == 200 and "ppmp teaching study" in page.text
        assert page.headers["referrer-policy"] == "no-referrer" and page.headers["cache-control"] == "no-store"
        assert client.get(bob).status_code == 200
        for wrong in (f"/p/{a_pid}/{b_token}", f"/p/{b_pid}/{a_token}", f"/p/{a_pid}/{a_token}x",
                      f"/p/hunknown/{a_token}"):
            assert client.get(wrong).status_code == 403, wrong
            with pytest.raises(WebSocketDenialResponse) as denied:
                with client.websocket_connect(ws_path(wrong)):
                    pass
            assert denied.value.status_code == 403
        with client.websocket_connect(ws_path(alice)) as ws:
            page = Page(ws)
            page.until("hello", lambda: page.hello is not None)
            assert page.hello["consent"] == CONSENT and page.hello["study"] == "web"
    # the links are the researcher's: participants are pseudonyms everywhere else
    assert a_pid != "alice" and a_pid.startswith("h") and len(a_pid) == 13
    assert oct((server.roster.root / "links.txt").stat().st_mode & 0o777) == "0o600"
    roster = (server.roster.root / "roster.json").read_text()
    assert "alice" not in roster and a_token not in roster and b_token not in roster
    # uvicorn names request paths in its log lines (at info): the server's filter takes the token out
    line = logging.LogRecord("uvicorn.error", logging.INFO, __file__, 1, '%s - "WebSocket %s" [accepted]',
                             ("127.0.0.1:50000", ws_path(alice)), None)
    RedactTokens().filter(line)
    assert a_token not in line.getMessage() and f"/ws/{a_pid}/<token>" in line.getMessage()


def test_a_participant_teaches_over_the_websocket_and_the_session_replays_bit_for_bit(study, store, tmp_path):
    server = study(conditions=[{"agent": "ppmp", "env": PENDULUM, "episodes": 2, "max_episode_steps": 20,
                                "eval_every": 0, "fps": 20, "agent_overrides": dict(TINY)}])
    with TestClient(server.app) as client, client.websocket_connect(ws_path(links(server)["alice"])) as ws:
        page = Page(ws)
        page.until("hello", lambda: page.hello is not None)
        page.key("ArrowRight", True)  # before consent: refused, nothing runs yet
        page.until("refusal", lambda: page.errors)
        assert "no session is running" in page.errors[-1] and "consent" in page.errors[-1]
        page.send({"type": "consent"})
        page.until("first paused frame", lambda: page.frames and page.status.get("paused"))
        keys = {k["key"] for k in page.status["keys"]}
        assert keys == {"Left", "Right"} and any("+1" == k["value"] and k["quantity"] == "torque"
                                                 for k in page.status["keys"])
        page.press("Space")
        page.step_at_least(2)
        page.key("ArrowRight", True)
        send_malformed(page)  # answered one line each, and the session goes on
        page.step_at_least(9)
        page.key("ArrowRight", False)
        page.step_at_least(3, episode=2)
        page.key("ArrowLeft", True)
        page.step_at_least(8, episode=2)
        page.key("ArrowLeft", False)
        page.until("the study's end", lambda: page.done is not None)
        assert "every condition" in page.done
    client_, (run,) = recorded_run(store)
    assert run.info.status == "FINISHED"
    tags = run.data.tags
    pid = links(server)["alice"].split("/")[2]
    assert (tags["participant"], tags["study"], tags["condition"], tags["condition_position"], tags["teacher"]) == \
        (pid, "web", f"ppmp-{PENDULUM}", "1", "human")
    token = links(server)["alice"].split("/")[3]
    assert not any(token in v or "alice" in v for v in [*tags.values(), *run.data.params.values()])
    session = session_of(client_, run.info.run_id, tmp_path)
    assert session.source == "browser" and session.participant == pid and token not in session.to_json()
    # every key event the page sent, in order, with the frame it had on screen and the step that frame showed
    assert [(k.code, k.down, k.seq, k.frame) for k in session.inputs] == \
        [(m["code"], m["down"], m["seq"], m["frame"]) for m in page.sent[1:]]  # the one before consent: refused
    # (a status can be replaced by the next before it is sent: compare where the page has the frame's)
    known = [k for k in session.inputs if any(s["frame"] == k.frame for s in page.statuses)]
    assert known and all(k.seen == page.step_of(k.frame) for k in known)
    assert all(b.server_ns >= a.server_ns and k.recorded_ns >= k.server_ns
               for (a, b), k in zip(pairwise(session.inputs), session.inputs[1:], strict=True))
    right = [(e.episode, e.step) for e in session.events if e.h == (1.0,)]
    left = [(e.episode, e.step) for e in session.events if e.h == (-1.0,)]
    assert right and left and max(right) < min(left) and len(right) + len(left) == len(session.events)
    assert all(e.latency is not None and e.rtt is not None and e.rtt > 0 for e in session.events)
    assert_replays_bit_for_bit(client_, run, session, tmp_path)


def send_malformed(page: Page) -> None:
    """Bad messages, each answered with one line naming what was wrong and what was expected."""
    for bad, said in (("{oops", "not JSON"), (json.dumps({"type": "key", "code": "ArrowLeft"}), "missing down"),
                      (json.dumps({"type": "shout"}), "unknown message type 'shout'"), (b"\x00\x01", "binary")):
        before = len(page.errors)
        if isinstance(bad, bytes):
            page.ws.send_bytes(bad)
        else:
            page.ws.send_text(bad)
        page.until(f"an answer to {bad!r}", lambda: len(page.errors) > before)  # noqa: B023
        assert said in page.errors[-1] and "\n" not in page.errors[-1] and "expected" in page.errors[-1]


def test_a_reload_finds_the_run_paused_where_it_was_and_resumes_it(study, store, tmp_path):
    server = study(conditions=[{"agent": "ppmp", "env": PENDULUM, "episodes": 2, "max_episode_steps": 40,
                                "eval_every": 0, "fps": 50, "agent_overrides": dict(TINY)}])
    alice = links(server)["alice"]
    with TestClient(server.app) as client:
        with client.websocket_connect(ws_path(alice)) as ws:
            first = Page(ws)
            first.until("hello", lambda: first.hello is not None)
            first.send({"type": "consent"})
            first.until("paused", lambda: first.status.get("paused"))
            first.press("Space")
            first.key("ArrowRight", True)
            first.step_at_least(6)
        # the page is gone (closed, reloaded): the session pauses at its next step and stays there
        display = server.slots[alice.split("/")[2]].display
        deadline = time.monotonic() + 30
        while display.connected or not server.slots[alice.split("/")[2]].worker.is_alive():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.3)
        with client.websocket_connect(ws_path(alice)) as ws:
            again = Page(ws)
            again.until("the paused frame", lambda: again.frames and again.status)
            assert again.hello["consent"] is None  # agreed once
            assert again.status["paused"] and again.status["episode"] == 1
            at, frame = again.status["step"], again.shown
            time.sleep(0.3)
            again.pump()  # a ping at most: nothing stepped while paused
            assert (again.status["step"], again.shown) == (at, frame) and at >= 6
            again.press("Space")
            again.step_at_least(at + 3)
            assert again.status["h"] is None  # ArrowRight was held when the page went: released then
            again.until("the end", lambda: again.done is not None)
    client_, (run,) = recorded_run(store)
    assert run.info.status == "FINISHED" and run.data.tags["ended_by"] == "done"
    session = session_of(client_, run.info.run_id, tmp_path)
    assert len(session.returns) == 2 and replay_session(session, None)[0].train_returns == session.returns
    assert [k.seq for k in session.inputs] == [0, 1, 2, 0, 1]  # both pages' events, none lost


def test_a_dropout_aborts_the_run_keeping_its_episodes_and_the_return_goes_on(study, store, tmp_path):
    server = study(runs=2, resume_seconds=0.5, conditions=[{
        "agent": "ppmp", "env": PENDULUM, "episodes": 2, "max_episode_steps": 40, "eval_every": 0, "fps": 50,
        "agent_overrides": dict(TINY)}])
    alice = links(server)["alice"]
    pid = alice.split("/")[2]
    with TestClient(server.app) as client:
        with client.websocket_connect(ws_path(alice)) as ws:
            page = Page(ws)
            page.until("hello", lambda: page.hello is not None)
            page.send({"type": "consent"})
            page.until("paused", lambda: page.status.get("paused"))
            page.press("Space")
            page.key("ArrowLeft", True)
            page.step_at_least(2, episode=2)
        slot = server.slots[pid]
        slot.worker.join(30)
        assert not slot.worker.is_alive()  # gone too long: the run ended
        client_, runs = recorded_run(store)
        (run,) = runs
        assert run.info.status == "KILLED"
        assert (run.data.tags["aborted"], run.data.tags["ended_by"], run.data.tags["episodes_finished"]) == \
            ("dropout", "dropout", "1")
        session = session_of(client_, run.info.run_id, tmp_path / "a")
        assert len(session.returns) == 1 and session.ended_by == "dropout"
        assert session.events and {e.episode for e in session.events} == {1, 2}  # the unfinished one's too
        journal = Session.load(server.roster.journal_path(pid, f"ppmp-{PENDULUM}/recorded-1"))
        assert journal.to_json() == session.to_json()
        # back later: the next run, paused at its start
        with client.websocket_connect(ws_path(alice)) as ws:
            back = Page(ws)
            # the page first gets the screen it left (run 1's last), then the next run, paused at its start
            back.until("the next run", lambda: back.status.get("title") == "Recorded run 2 / 2")
            assert back.status["paused"] and (back.status["episode"], back.status["step"]) == (1, 0)
            back.press("Space")
            back.until("the end", lambda: back.done is not None)
    _, runs = recorded_run(store)
    assert sorted((r.data.tags["run_index"], r.info.status) for r in runs) == [("1", "KILLED"), ("2", "FINISHED")]


def test_the_paper_protocol_in_a_latin_square_order_tags_each_run(study, store):
    cond = {"episodes": 1, "max_episode_steps": 5, "eval_every": 0, "fps": 1000, "agent_overrides": dict(TINY)}
    server = study(protocol="paper", runs=1, participants=["alice", "bob"],
                   conditions=[{"agent": "ppmp", "env": PENDULUM, **cond}, {"agent": "ddpg", "env": PENDULUM, **cond}])
    titles = []
    with TestClient(server.app) as client, client.websocket_connect(ws_path(links(server)["bob"])) as ws:
        page = Page(ws)
        page.until("hello", lambda: page.hello is not None)
        page.send({"type": "consent"})
        while page.done is None:
            page.until("a paused phase or the end", lambda: page.done is not None or (
                page.status.get("paused") and page.status.get("title") not in titles[-1:]))
            if page.done is None:
                titles.append(page.status["title"])
                page.press("Space")
    assert titles == ["Demo (oracle feedback)", "Practice run", "Recorded run 1 / 1"] * 2
    _, runs = recorded_run(store)
    # bob is the second participant: the second row of the square, ddpg first
    assert sorted((r.data.tags["condition_position"], r.data.tags["agent"], r.data.tags["phase"],
                   r.data.tags["protocol"]) for r in runs) == [("1", "ddpg", "recorded", "paper"),
                                                               ("2", "ppmp", "recorded", "paper")]


@needs_proc
def test_a_server_killed_mid_run_loses_nothing_recorded(tmp_path, store):
    """The real command in a subprocess, a websocket participant, SIGKILL mid-run; the next server ends the run
    as aborted with its journal (every finished episode, every event) as session.json."""
    websockets = pytest.importorskip("websockets.sync.client")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = write_protocol(tmp_path, conditions=[{"agent": "ppmp", "env": PENDULUM, "episodes": 3,
                                                 "max_episode_steps": 40, "eval_every": 0, "fps": 50,
                                                 "agent_overrides": dict(TINY)}])
    state = tmp_path / "state"
    proc = subprocess.Popen([sys.executable, "-m", "ppmp.cli", "serve-teach", str(path), "--port", str(port),
                             "--state", str(state), "--tracking-uri", store], cwd=tmp_path,
                            env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1)
                break
            except OSError:
                assert proc.poll() is None and time.monotonic() < deadline, "the server did not start"
                time.sleep(0.2)
        alice = next(line.split("\t")[1] for line in (state / "links.txt").read_text().splitlines()
                     if line.startswith("alice"))
        assert alice.startswith(f"http://127.0.0.1:{port}/p/")
        bound = listening(descendants(proc.pid))
        assert ("127.0.0.1", port) in bound and not_loopback(bound) == []  # loopback only, without --host
        with websockets.connect(alice.replace("http://", "ws://").replace("/p/", "/ws/"), open_timeout=30,
                                close_timeout=1) as ws:
            page = Page(_Sync(ws))
            page.until("hello", lambda: page.hello is not None)
            page.send({"type": "consent"})
            page.until("paused", lambda: page.status.get("paused"))
            page.press("Space")
            page.key("ArrowRight", True)
            page.step_at_least(10, episode=2)
            proc.send_signal(signal.SIGKILL)
            proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
        err = proc.stderr.read() if proc.stderr else ""
    assert "serving http://127.0.0.1:" in err and alice.split("/")[5] not in err  # no link (token) printed
    server = StudyServer(load_protocol(path), state, store, f"http://127.0.0.1:{port}")
    try:
        assert server.recovered == [f"{alice.split('/')[4]}/ppmp-{PENDULUM}/recorded-1"]
        client, (run,) = recorded_run(store)
        assert run.info.status == "KILLED" and run.data.tags["aborted"] == "server_stopped"
        session = session_of(client, run.info.run_id, tmp_path)
        assert len(session.returns) >= 1 and session.ended_by == "server_stopped"
        assert [k.seq for k in session.inputs[:3]] == [0, 1, 2] and session.events
        assert replay_session(session, None)[0].train_returns == session.returns
        assert server.remaining(server.slots[alice.split("/")[4]]) == []  # the aborted run is not rerun
    finally:
        server.roster.close()


class _Sync:
    """websockets' sync client as the TestClient's websocket (receive, send_text) for Page."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws

    def receive(self) -> dict:
        data = self.ws.recv(timeout=30)
        return {"type": "websocket.send", "bytes": data} if isinstance(data, bytes) else \
            {"type": "websocket.send", "text": data}

    def send_text(self, text: str) -> None:
        self.ws.send(text)


# -- the display's bounds ------------------------------------------------------------------------------

def test_an_unread_connection_keeps_only_the_newest_frame_and_the_session_never_waits():
    loop = asyncio.new_event_loop()
    try:
        conn = Connection(loop)
        display = BrowserDisplay(resume_seconds=30)
        display.attach(conn)
        view = View(keymap_for(PENDULUM, 1))
        frame = np.zeros((40, 60, 3), np.uint8)
        t0 = time.monotonic()
        for i in range(200):  # a client that never reads: nothing is sent, the worker goes on
            frame = frame.copy()
            frame[0, 0, 0] = i % 256
            view.step = i
            display.show(frame, view)
        assert time.monotonic() - t0 < 10
        for i in range(100):
            conn.put_message(json.dumps({"type": "ping", "id": i}))
        batch = conn.batch()
        frames = [b for b in batch if isinstance(b, bytes)]
        assert len(frames) == 1 and struct.unpack(">I", frames[0][:4]) == (199,)  # the newest only
        assert conn.frames_dropped == 199 and conn.messages_dropped == 100 - 64
        assert json.loads(batch[-2])["step"] == 199  # the newest status
        # key events are never dropped: all of them reach the key state, in order
        controls = KeyControls(keymap_for(PENDULUM, 1))
        for n in range(50):
            display.receive(parse_message(json.dumps({"type": "key", "code": "ArrowRight", "down": n % 2 == 0,
                                                      "seq": n, "frame": 3, "t": 1.0, "shown": 0.5})), n)
        display.pump(controls)
        assert controls.tapped == {"right"} and controls.held == set()  # pressed 25 times, released last
    finally:
        loop.close()


# -- the protocol file ---------------------------------------------------------------------------------

def test_a_protocol_file_typo_is_one_line_with_did_you_mean_and_exit_2(tmp_path):
    path = write_protocol(tmp_path)
    text = path.read_text().replace("resume_seconds:", "resume_second:")
    path.write_text(text)
    proc = run_main("serve-teach", str(path), "--state", str(tmp_path / "state"), cwd=tmp_path)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "resume_second: unknown key; did you mean resume_seconds?" in lines[0]
    assert not (tmp_path / "state").exists() and not (tmp_path / "mlflow.db").exists()
    for over, said in ((dict(conditions=[{"agent": "ppmq", "env": PENDULUM}]), "conditions[0].agent: unknown agent"),
                       (dict(participants=0), "participants: expected a count of participants"),
                       (dict(protocol="paper", conditions=[{"agent": "ppmp", "env": "WebTestDrawn-v0"}]),
                        "conditions[0].env: protocol paper demonstrates with the synthetic oracle")):
        proc = run_main("serve-teach", str(write_protocol(tmp_path, **over)), cwd=tmp_path)
        assert proc.returncode == 2 and said in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    proc = run_main("serve-teach", str(write_protocol(tmp_path, participants=3, conditions=[
        {"agent": a, "env": PENDULUM} for a in ("ppmp", "pmp", "ddpg")])), "--check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "p01: ppmp-Pendulum-v1, pmp-Pendulum-v1, ddpg-Pendulum-v1" in proc.stderr
    assert "p02: pmp-Pendulum-v1, ddpg-Pendulum-v1, ppmp-Pendulum-v1" in proc.stderr


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_the_latin_square_balances_positions_and_for_even_n_carryover(n):
    rows = latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    assert all(sorted(r) == list(range(n)) for r in rows)
    for position in range(n):  # each condition equally often in each position
        counts = np.bincount([r[position] for r in rows], minlength=n)
        assert (counts == len(rows) // n).all()
    follows = np.zeros((n, n), int)
    for r in rows:
        for a, b in pairwise(r):
            follows[a, b] += 1
    off = follows[~np.eye(n, dtype=bool)]
    assert (off == (1 if n % 2 == 0 else 2)).all() or n == 1  # every ordered pair adjacent equally often


# -- the session format and what is measured -------------------------------------------------------------

def _run_config() -> RunConfig:
    return RunConfig(env_id=PENDULUM, agent="ddpg", episodes=1, max_episode_steps=8, eval_every=0,
                     agent_overrides=dict(TINY))


def _config() -> dict:
    return config_to_dict(human_config(_run_config()))


def test_a_format_1_window_session_still_loads_and_replays():
    """A session file written before format 2 (window sessions only, no key timings) reads and replays."""
    config = _config()
    events = [FeedbackEvent(1, 2, (1.0,), 0.5), FeedbackEvent(1, 3, (1.0,), 0.55)]
    returns = train(human_config(_run_config()).resolve(), teacher=ReplayTeacher(events)).train_returns
    old = {"format": "ppmp-human-session/1", "episodes_finished": 1, "participant": "P01", "config": config,
           "act_dim": 1, "events": [{"episode": 1, "step": 2, "t": 0.5, "h": [1.0]},
                                    {"episode": 1, "step": 3, "t": 0.55, "h": [1.0]}],
           "returns": returns, "ended_by": None, "started_at": "2026-01-01T00:00:00+00:00", "fps": 20.0,
           "phase": "recorded", "keys": [], "run_id": None}
    session = Session.from_json(json.dumps(old))
    assert session.source == "window" and session.inputs == [] and session.events == events
    assert replay_session(session, None)[0].train_returns == returns
    again = json.loads(session.to_json())
    assert again["format"] == "ppmp-human-session/2" and "latency" not in again["events"][0]
    assert Session.from_json(session.to_json()) == session


def test_measured_lags_fit_the_delay_model_and_fit_steps_reports_it():
    def press(seq: int, seen: int, applied: int, shown: float = 10.0) -> KeyInput:
        return KeyInput("ArrowRight", True, seq, seq, shown + 80.0, shown, seq, seq, 0.004, (1, seen), (1, applied),
                        "right")

    lags = [2, 3, 3, 3, 4, 4, 5, 2, 3, 9]
    inputs = [press(i, 10 * i, 10 * i + k) for i, k in enumerate(lags)]
    inputs += [KeyInput("Space", True, 99, 0, 1.0, 0.5, 0, 0, None, (1, 5), (1, 5), "pause"),  # a session key
               KeyInput("ArrowRight", True, 98, 0, 1.0, 0.5, 0, 0, None, (1, 5), (1, 5), "right"),  # while paused
               KeyInput("ArrowRight", True, 97, 0, 1.0, 0.5, 0, 0, None, (1, 199), (2, 1), "right")]  # a new episode
    session = Session("h1", _config(), 1, inputs=inputs, source="browser")
    measured = latencies([session, Session("P01", _config(), 1)])  # a window session measures nothing
    assert measured.lag.tolist() == lags and np.allclose(measured.display_to_key, 0.08)
    fit = fit_delay(measured)
    assert (fit.k_min, fit.k_max, fit.median, fit.presses) == (2, 5, 3.0, 10)
    assert fit.model() == {"delay": {"k_min": 2, "k_max": 5}} and fit.rtt == pytest.approx(0.004)
    trace = StepTrace(1, [1] * 6, [np.ones(1)] * 6, [True] * 6, [np.ones(1)] * 6)
    assert fit_steps([trace]).delay_source == "agreement"
    by_latency = fit_steps([trace], measured=measured)
    assert by_latency.delay == 3 and by_latency.delay_source == "measured" and by_latency.measured == fit
    with pytest.raises(ValueError, match="no key presses with measured latency"):
        fit_delay(latencies([Session("P01", _config(), 1)]))


# -- a real browser -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def chromium():
    """Headless Chromium through Playwright (Debian's chromium, never Playwright's download); required under CI."""
    from tests.browser import launch, require

    require()
    from playwright.sync_api import sync_playwright  # the dev extra, checked by require() above

    with sync_playwright() as p:
        browser = launch(p)
        yield browser
        browser.close()


def wait_js(page: Any, expression: str, timeout: float = 60.0) -> None:
    """Poll a page expression until it is true. Through the DevTools protocol's evaluate, which the page's
    Content-Security-Policy (no eval) does not govern; Playwright's wait_for_function evaluates in the page."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise AssertionError(f"not true within {timeout}s: {expression}; the page shows "
                                 f"{' '.join(page.inner_text('body').split())[:300]!r}")
        time.sleep(0.05)


@needs_proc
def test_a_real_browser_teaches_and_its_session_replays_to_the_live_learner(chromium, study, store, tmp_path,
                                                                           screenshots):
    server = study(conditions=[{"agent": "ppmp", "env": PENDULUM, "episodes": 2, "max_episode_steps": 50,
                                "eval_every": 0, "fps": 40, "agent_overrides": dict(TINY)}])
    with serve_in_thread(server.app) as (_, (host, port)):
        assert host == "127.0.0.1" and ("127.0.0.1", port) in listening([os.getpid()])  # the server binds loopback
        page = chromium.new_page(viewport={"width": 1280, "height": 800})
        try:
            page.goto(f"http://{host}:{port}{links(server)['alice']}")
            wait_js(page, "window.ppmp.state === 'consent'")
            assert CONSENT in page.inner_text("#consent")
            page.click("#agree")
            wait_js(page, "window.ppmp.shown >= 0 && window.ppmp.status && window.ppmp.status.paused")
            shown = page.inner_text("#keys")
            assert "Right:" in shown and "+1 torque, counter-clockwise" in shown and "Left:" in shown
            page.screenshot(path=str(screenshots / "teach-browser-paused.png"))
            page.keyboard.press("Space")
            wait_js(page, "window.ppmp.status && !window.ppmp.status.paused && window.ppmp.status.step > 3")
            before = page.evaluate("window.ppmp.shown")
            page.keyboard.down("ArrowRight")
            page.keyboard.down("ArrowRight")  # auto-repeat: the page sends one keydown
            after = page.evaluate("window.ppmp.shown")
            wait_js(page, "window.ppmp.status.step > 15 || window.ppmp.status.episode > 1")
            page.screenshot(path=str(screenshots / "teach-browser.png"))
            page.keyboard.up("ArrowRight")
            wait_js(page, "window.ppmp.state === 'done'")
            assert "every condition" in page.inner_text("#done")
        finally:
            page.close()
    client, (run,) = recorded_run(store)
    session = session_of(client, run.info.run_id, tmp_path)
    codes = [(k.code, k.down) for k in session.inputs]
    assert codes == [("Space", True), ("Space", False), ("ArrowRight", True), ("ArrowRight", False)]
    right = session.inputs[2]
    assert before <= right.frame <= after and right.seen is not None and right.lag is not None and right.lag >= 1
    assert right.display_to_key is not None and right.display_to_key >= 0
    assert [e.h for e in session.events] and all(e.h == (1.0,) for e in session.events)
    assert_replays_bit_for_bit(client, run, session, tmp_path)
