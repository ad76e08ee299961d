"""``ppmp serve-teach``: a teaching study served to participants' browsers, from a protocol file.

A command of its own rather than ``ppmp teach --web``: it serves a study (many participants, a protocol
file, an address), where ``ppmp teach`` runs one person's session in a window from run flags; the two share
the session loop and the session format, and ``ppmp teach --replay`` replays either kind.
"""

from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from harness.human.keymap import help_text
from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, add_store_options, one_torch_thread, port_number

DESCRIPTION = """\
Serve a teaching study: each participant opens their own link in a browser, agrees to the consent text,
and teaches the protocol file's conditions in their counterbalanced order (with `protocol: paper`, a
demonstration and a test run before each condition's recorded runs), giving corrective feedback with the
keys below. The env and the learner run
here, one thread a participant; every recorded run is tracked (experiment and tags from the protocol
file, the participant by a pseudonym) with its session.json, which `ppmp teach --replay` replays bit for
bit. The links are written to STATE/links.txt, never printed or logged. Binds 127.0.0.1 (this machine)
unless --host says otherwise. docs/guide/teaching.md has the protocol file, the latency fields and the
security notes.
"""

#: The loopback addresses: any other --host makes the study reachable from elsewhere.
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve-teach", help=COMMANDS["serve-teach"].help, description=DESCRIPTION,
                       epilog=help_text(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("protocol", type=Path, metavar="PROTOCOL", help="the study's protocol file (YAML)")
    p.add_argument("--host", default=None,
                   help="address to bind (default: 127.0.0.1, reachable from this machine only); another one "
                        "prints a warning")
    p.add_argument("--port", type=port_number, default=8765, help="port to bind (default: 8765)")
    p.add_argument("--state", type=Path, default=None, metavar="DIR",
                   help="the study's state folder: pseudonym secret, hashed tokens, consent, progress, journals "
                        "(default: teach-state/STUDY)")
    p.add_argument("--url", default=None, metavar="URL",
                   help="the address participants reach the server at, for their links (default: "
                        "http://HOST:PORT; e.g. the https address of a reverse proxy)")
    p.add_argument("--check", action="store_true",
                   help="check the protocol file, print each participant's order of the conditions, and exit")
    add_store_options(p, None)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    # startup time: `ppmp serve-teach --help` loads no torch, MLflow or uvicorn
    from harness.human.protocol import load_protocol

    protocol = load_protocol(args.protocol)  # a bad file: one line, exit 2, nothing created
    err = sys.stderr
    if args.check:
        print(f"{args.protocol}: study {protocol.study!r}, {len(protocol.participants)} participants, "
              f"{len(protocol.conditions)} conditions, protocol {protocol.protocol} with {protocol.runs} recorded "
              f"runs each, experiment {protocol.experiment!r}", file=err)
        for i, pid in enumerate(protocol.participants):
            print(f"  {pid}: {', '.join(c.name for c in protocol.order(i))}", file=err)
        return 0
    host = args.host or "127.0.0.1"
    if args.host is not None and args.host not in LOOPBACK:
        print(f"ppmp serve-teach: warning: binding {host}: anyone who can reach this machine on port {args.port} "
              "can open the pages; a link's token is the only secret, and plain http carries it unencrypted "
              "(serve through an https reverse proxy beyond a trusted network)", file=err)
    sock = _bind(host, args.port)
    return _serve(args, protocol, host, sock)


def _bind(host: str, port: int) -> socket.socket:
    """The listening socket, bound before anything is created (a port in use is one line)."""
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise CliError(f"--host {host} --port {port}: cannot bind ({exc.strerror or exc}); expected a free port "
                       "on an address of this machine") from None
    return sock


def _serve(args: argparse.Namespace, protocol, host: str, sock: socket.socket) -> int:
    # startup time, as in handle(): torch (the learner), MLflow (the store) and uvicorn load here
    import uvicorn

    from harness.human.roster import RosterError  # startup time, as uvicorn above
    from harness.human.server import StudyServer, uvicorn_config
    from harness.tracking import TrackingError

    one_torch_thread()
    port = sock.getsockname()[1]
    state = args.state or Path("teach-state") / protocol.study
    base_url = (args.url or f"http://{host}:{port}").rstrip("/")
    try:
        server = StudyServer(protocol, state, args.tracking_uri, base_url)
    except (RosterError, TrackingError) as exc:
        sock.close()
        raise CliError(str(exc)) from None
    err = sys.stderr
    try:
        print(f"study {protocol.study!r}: {len(protocol.participants)} participants, {len(protocol.conditions)} "
              f"conditions ({protocol.counterbalance}), protocol {protocol.protocol} with {protocol.runs} recorded "
              f"runs each; runs go to experiment {protocol.experiment!r} in {server.tracker.uri}", file=err)
        if server.recovered:
            print(f"{len(server.recovered)} phases a previous server was in are ended as aborted "
                  "(KILLED, tag aborted=server_stopped; their finished episodes and session.json kept)", file=err)
        print(f"participant links: {state / 'links.txt'} ({len(server.roster.new_links)} new); state: {state}",
              file=err)
        print(f"serving {base_url} on {host}:{port}; Ctrl-C stops (a run in progress ends KILLED, tag "
              "aborted=server_stopped, nothing recorded is lost)", file=err)
        uvicorn.Server(uvicorn_config(server.app, host, port)).run(sockets=[sock])
    finally:
        server.roster.close()
        sock.close()
    return 0
