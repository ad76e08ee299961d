"""Serve optuna-dashboard on a study's storage, in this process, until Ctrl-C.

optuna-dashboard is a WSGI app (``optuna_dashboard.wsgi``); it runs here on the
standard library's threaded WSGI server, as its own CLI does, so there is no
child process to clean up: Ctrl-C (KeyboardInterrupt) ends ``serve_forever``,
the socket is closed, and the call returns.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from socketserver import ThreadingMixIn
from wsgiref.simple_server import WSGIRequestHandler, WSGIServer, make_server

from harness.tools.ui import UiError, check_port, server_url

log = logging.getLogger(__name__)

INSTALL = "pip install optuna-dashboard (or the `dashboard` extra: pip install 'ppmp-harness[dashboard]')"


class DashboardError(UiError):
    """The dashboard cannot be served as asked; the message names what and what to do."""


@dataclass(frozen=True)
class DashboardConfig:
    """Where the dashboard listens."""

    host: str = "127.0.0.1"
    """Interface to bind; 127.0.0.1 keeps it on this machine."""
    port: int = 8080
    """TCP port (optuna-dashboard's own default)."""

    @property
    def base_url(self) -> str:
        return server_url(self.host, self.port)

    def study_url(self, study_id: int, page: str = "") -> str:
        """A study's page: its history and parameter importances (``""``), ``trials``, ``analytics``, ..."""
        return f"{self.base_url}/dashboard/studies/{study_id}" + (f"/{page}" if page else "")


class _ThreadingServer(ThreadingMixIn, WSGIServer):
    daemon_threads = True  # a browser's open request must not hold the stop up
    allow_reuse_address = True


class _QuietHandler(WSGIRequestHandler):
    def log_message(self, format, *args) -> None:
        log.debug("dashboard: " + format, *args)


def make_dashboard(storage, config: DashboardConfig) -> WSGIServer:
    """A bound server for optuna-dashboard on ``storage`` (an Optuna storage or its URL); serve_forever() runs it."""
    try:
        import optuna_dashboard  # optional: the dashboard extra (INSTALL)
    except ImportError:
        raise DashboardError(f"optuna-dashboard is not installed: {INSTALL}") from None
    check_port(config.host, config.port)
    app = optuna_dashboard.wsgi(storage)
    return make_server(config.host, config.port, app, server_class=_ThreadingServer, handler_class=_QuietHandler)


def serve(server: WSGIServer, on_ready: Callable[[], None] = lambda: None) -> None:
    """Serve until KeyboardInterrupt (Ctrl-C; callers map SIGTERM to it too), then close the socket."""
    try:
        on_ready()
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
