"""Load on the browser study's server: N scripted participants at once on loopback, for a bounded time.

    python -m studies.bench.teach_load [--participants 8] [--seconds 20] [--fps 20] [--stalled 0] [--full-size]

Serves a StudyServer (harness/human/server.py) from this process on 127.0.0.1 with a protocol made here
(N participants, one Pendulum-v1 PPMP condition, ``protocol: none``, one recorded run that outlasts the
bound), a store and a state folder in a temporary directory. Each participant is a websocket client thread
(websockets' sync client) that agrees, starts the run, then presses and releases ArrowLeft or ArrowRight
every 0.1-0.4 s (its own numpy Generator, seeded by its index), answering pings and counting frames; at
the bound it sends Esc, which ends the run with its session.json. ``--stalled K``: K of them stop reading
after the start (their socket fills), to show that the others keep their frame rate.

Prints, per participant, the frames per second it received and its key events sent and recorded; over all
of them, the event-to-record latency (when the session's loop took an event into its key state, minus when
the client sent it: both ``time.monotonic_ns`` of this host; the Space that starts each run, which waits for the
run to be set up, left out) as median and p99; and whether every event sent (by its seq) is in the recorded
session. Exit status 1 when an event was lost. The participants' clients run in this process too.

The networks are the tests' tiny ones unless ``--full-size`` (the paper's 400-300: the update's cost per
step, which the worker threads share the CPU for).
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

#: The tests' tiny networks (tests/conftest.py TINY): the server's own cost, not the update's.
TINY = {"hidden": [16, 16], "batch_size": 8, "learning_starts": 8}


@dataclass
class Participant:
    """One scripted page: what it sent and received."""

    index: int
    url: str
    stalled: bool = False
    frames: int = 0
    first_frame: float | None = None
    last_frame: float | None = None
    sent: dict[int, int] = field(default_factory=dict)
    """seq -> time.monotonic_ns() when sent."""
    error: str | None = None

    @property
    def fps(self) -> float:
        if self.first_frame is None or self.last_frame is None or self.last_frame <= self.first_frame:
            return 0.0
        return (self.frames - 1) / (self.last_frame - self.first_frame)


def run_participant(p: Participant, until: float, start: threading.Barrier) -> None:
    """Agree, start, press keys until ``until`` (time.monotonic), then Esc."""
    from websockets.sync.client import connect  # the dev extra's client, only for this benchmark

    rng = np.random.default_rng(p.index)
    seq, shown = 0, -1
    try:
        with connect(p.url, open_timeout=60, close_timeout=2, max_size=2**24) as ws:
            def send_key(code: str, down: bool) -> None:
                nonlocal seq
                now = time.monotonic_ns()
                ws.send(json.dumps({"type": "key", "code": code, "down": down, "seq": seq, "frame": shown,
                                    "t": now / 1e6, "shown": None}))
                p.sent[seq] = now
                seq += 1

            ws.send(json.dumps({"type": "consent"}))
            start.wait(timeout=120)
            send_key("Space", True)
            send_key("Space", False)
            next_key = time.monotonic() + rng.uniform(0.1, 0.4)
            held: str | None = None
            while time.monotonic() < until:
                if not p.stalled:
                    try:
                        msg = ws.recv(timeout=0.05)
                    except TimeoutError:
                        msg = None
                    if isinstance(msg, bytes):
                        (shown,) = struct.unpack(">I", msg[:4])
                        p.frames += 1
                        p.last_frame = time.monotonic()
                        p.first_frame = p.first_frame or p.last_frame
                    elif msg is not None:
                        data = json.loads(msg)
                        if data["type"] == "ping":
                            ws.send(json.dumps({"type": "pong", "id": data["id"]}))
                else:
                    time.sleep(0.05)
                if time.monotonic() >= next_key:
                    if held is None:
                        held = str(rng.choice(["ArrowLeft", "ArrowRight"]))
                        send_key(held, True)
                    else:
                        send_key(held, False)
                        held = None
                    next_key = time.monotonic() + rng.uniform(0.1, 0.4)
            send_key("Escape", True)  # ends the run: a keyup after it would reach no session
    except Exception as exc:  # a benchmark reports what failed and goes on with the others
        p.error = f"{type(exc).__name__}: {exc}"


def protocol_file(folder: Path, participants: int, fps: float, full_size: bool) -> Path:
    condition: dict[str, Any] = {"agent": "ppmp", "env": "Pendulum-v1", "episodes": 50, "eval_every": 0, "fps": fps}
    if not full_size:
        condition["agent_overrides"] = dict(TINY)
    path = folder / "load.yaml"
    path.write_text(yaml.safe_dump({"study": "load", "participants": participants, "conditions": [condition],
                                    "protocol": "none", "runs": 1, "consent": "A load benchmark."}))
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=20.0, help="how long the participants teach")
    parser.add_argument("--fps", type=float, default=20.0, help="env steps per second of every session")
    parser.add_argument("--stalled", type=int, default=0, help="participants that stop reading after the start")
    parser.add_argument("--full-size", action="store_true", help="the paper's networks, not the tiny ones")
    args = parser.parse_args(argv)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

    # torch, MLflow and uvicorn load here, after the arguments are read
    from harness.human.protocol import load_protocol
    from harness.human.server import StudyServer, serve_in_thread
    from harness.human.session import Session
    from harness.threads import one_torch_thread

    one_torch_thread()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        protocol = load_protocol(protocol_file(folder, args.participants, args.fps, args.full_size))
        server = StudyServer(protocol, folder / "state", f"sqlite:///{folder}/mlflow.db", "http://127.0.0.1")
        with serve_in_thread(server.app) as (_, (host, port)):
            paths = [line.split("\t")[1].removeprefix("http://127.0.0.1")
                     for line in (folder / "state" / "links.txt").read_text().splitlines()]
            people = [Participant(i, f"ws://{host}:{port}{path.replace('/p/', '/ws/', 1)}",
                                  stalled=i < args.stalled) for i, path in enumerate(paths)]
            start = threading.Barrier(len(people))
            until = time.monotonic() + args.seconds + 2.0  # the connections' own start comes first
            threads = [threading.Thread(target=run_participant, args=(p, until, start)) for p in people]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            for slot in server.slots.values():  # Esc ends each run; wait for its session to be written
                if slot.worker is not None:
                    slot.worker.join(60)
        server.roster.close()
        latencies, lost = [], 0
        print(f"{len(people)} participants, {args.seconds:g} s at {args.fps:g} steps/s on {host} "
              f"({'full-size' if args.full_size else 'tiny'} networks, {args.stalled} stalled)")
        print("participant  frames/s  events sent  recorded  lost")
        for p, path in zip(people, paths, strict=True):
            pseudonym = path.split("/")[2]
            journal = server.roster.journal_path(pseudonym, f"{protocol.conditions[0].name}/recorded-1")
            session = Session.load(journal) if journal.exists() else None
            recorded = {k.seq: k for k in session.inputs} if session else {}
            origin = session.origin_ns if session and session.origin_ns else 0
            # from seq 2 on: the Space that starts the run waits for the run to be set up (agent, store)
            latencies += [(origin + recorded[s].recorded_ns - sent) / 1e6 for s, sent in p.sent.items()
                          if s in recorded and s >= 2]
            missing = len(set(p.sent) - set(recorded))
            lost += missing
            note = f"  ({p.error})" if p.error else ""
            print(f"{p.index:>11}  {p.fps:8.1f}  {len(p.sent):>11}  {len(recorded):>8}  {missing:>4}"
                  f"{'  stalled' if p.stalled else ''}{note}")
        lat = np.asarray(latencies)
        if lat.size:
            print(f"event-to-record latency: median {np.median(lat):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms "
                  f"over {lat.size} events")
        print(f"events lost: {lost}")
    return 1 if lost else 0


if __name__ == "__main__":
    sys.exit(main())
