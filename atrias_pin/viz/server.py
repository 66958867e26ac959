"""A small viewer server for looking at a run from a browser on another machine.

It serves exactly one page, the run's self-contained replay (:func:`atrias_pin.viz.html.render_html`),
at ``/`` and ``/index.html``, from memory: no file system access, no directory listing, 404 for any
other path (``../`` tricks included), 405 for methods other than GET and HEAD. It listens on
127.0.0.1 unless ``host`` says otherwise, so the usual way in from another machine is an SSH tunnel::

    ssh -N -L 7000:127.0.0.1:7000 user@workstation     # on the laptop
    # then open http://127.0.0.1:7000/ in the laptop's browser

(meshcat-python's own server, by contrast, listens on all interfaces, 0.0.0.0 and ::, whatever URL it
prints; this module does not use it.) The standard library's ``http.server`` does the serving.
"""

from __future__ import annotations

import errno
import ipaddress
import os
import socket
import socketserver
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable, Mapping
from urllib.parse import urlsplit

from .errors import PortInUseError, VizError
from .replay import DEFAULT_MAX_FRAMES, build_animation
from .runs import open_run

__all__ = ["ViewerServer", "start_server", "serve", "access_instructions", "CONTENT_SECURITY_POLICY"]

#: Sent with the page: scripts and styles inline only, images from data:/blob:, no connections.
CONTENT_SECURITY_POLICY = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
                           "img-src data: blob:; connect-src 'none'; base-uri 'none'; form-action 'none'; "
                           "frame-ancestors 'none'")


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def access_instructions(host: str, port: int, run_name: str = "the run") -> str:
    """The lines :func:`serve` prints: the URL, and how to reach it through an SSH tunnel."""
    url = f"http://{_url_host(host)}:{port}/"
    machine = socket.gethostname() or "workstation"
    lines = [f"Serving the replay of {run_name} at {url}  (Ctrl-C to stop)"]
    if _is_loopback(host):
        lines += [
            f"It listens on {host} only. To view it from another machine, open an SSH tunnel there:",
            f"    ssh -N -L {port}:127.0.0.1:{port} user@{machine}",
            f"then browse to http://127.0.0.1:{port}/",
        ]
    else:
        lines += [
            f"Warning: it listens on {host}, so anyone who can reach this machine on port {port} can "
            "view the run (no authentication, no encryption).",
            f"Safer: serve on 127.0.0.1 and use  ssh -N -L {port}:127.0.0.1:{port} user@{machine}",
        ]
    return "\n".join(lines)


class _Handler(BaseHTTPRequestHandler):
    server_version = "atrias-viewer"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def _route(self):
        path = urlsplit(self.path).path
        return self.server.files.get(path)

    def _send(self, status: HTTPStatus, body: bytes, content_type: str, head: bool) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", CONTENT_SECURITY_POLICY)
        self.send_header("Referrer-Policy", "no-referrer")
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _get(self, head: bool) -> None:
        entry = self._route()
        if entry is None:
            self._send(HTTPStatus.NOT_FOUND, b"404 not found: this server has only /\n",
                       "text/plain; charset=utf-8", head)
        else:
            self._send(HTTPStatus.OK, entry[0], entry[1], head)

    def do_GET(self):  # noqa: N802 (http.server's naming)
        self._get(head=False)

    def do_HEAD(self):  # noqa: N802
        self._get(head=True)

    def _refuse(self):
        self.send_response(HTTPStatus.METHOD_NOT_ALLOWED)
        self.send_header("Allow", "GET, HEAD")
        self.send_header("Content-Length", "0")
        self.end_headers()

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse  # noqa: N815

    def log_message(self, format, *args):  # noqa: A002 (http.server's signature)
        if self.server.log is not None:
            self.server.log(f"{self.address_string()} {format % args}")


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = 16
    allow_reuse_address = True  # SO_REUSEADDR: quick restarts; a live listener still blocks the port

    def __init__(self, address, files, log, family):
        self.address_family = family
        self.files = files
        self.log = log
        super().__init__(address, _Handler)

    def server_bind(self):  # no reverse DNS lookup (HTTPServer.server_bind calls getfqdn)
        socketserver.TCPServer.server_bind(self)
        host, port = self.server_address[:2]
        self.server_name, self.server_port = str(host), int(port)


class ViewerServer:
    """A running (or ready) viewer server over in-memory files.

    ``files``: URL path -> (body bytes, content type). ``host`` / ``port`` as given (port 0 picks a
    free port; :attr:`port` is the bound one). Raises :class:`PortInUseError` if the port is taken
    and :class:`VizError` for an address it cannot listen on. Use as a context manager, or call
    :meth:`start` (background thread) / :meth:`serve_forever` and :meth:`close`.
    """

    def __init__(self, files: Mapping[str, tuple[bytes, str]], host: str = "127.0.0.1",
                 port: int = 7000, log: Callable[[str], None] | None = None):
        if not isinstance(host, str) or not host:
            raise VizError(f"host = {host!r}: must be an IP address or host name, e.g. 127.0.0.1")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise VizError(f"port = {port!r}: must be an integer in [0, 65535] (0: any free port)")
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        try:
            self._server = _Server((host, port), dict(files), log, family)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(
                    f"port {port} on {host} is already in use (another viewer or program listens "
                    f"there): choose another one, e.g. --port {port + 1 if port < 65535 else 7000}") from None
            if isinstance(exc, socket.gaierror) or exc.errno in (errno.EADDRNOTAVAIL,):
                raise VizError(f"host = {host!r}: not an address of this machine ({exc.strerror or exc});"
                               " use 127.0.0.1 (then an SSH tunnel) or one of its addresses") from None
            if exc.errno == errno.EACCES:
                raise VizError(f"port = {port}: permission denied (ports below 1024 need privileges); "
                               "use e.g. 7000") from None
            raise VizError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self.host = host
        self.port = int(self._server.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The page's URL, e.g. ``http://127.0.0.1:7000/``."""
        return f"http://{_url_host(self.host)}:{self.port}/"

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        return tuple(self._server.server_address[:2])

    def start(self) -> "ViewerServer":
        """Serve in a background (daemon) thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._server.serve_forever, name="atrias-viewer",
                                            daemon=True)
            self._thread.start()
        return self

    def serve_forever(self) -> None:
        """Serve in this thread until :meth:`close` (from another thread) or KeyboardInterrupt."""
        self._server.serve_forever()

    def close(self) -> None:
        """Stop serving and release the port."""
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join(timeout=5)
            self._thread = None
        self._server.server_close()

    def __enter__(self) -> "ViewerServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def _viewer_files(run_dir, fps, speed, **options) -> tuple[dict[str, tuple[bytes, str]], str]:
    from .html import render_html

    run = open_run(run_dir)
    recorded = build_animation(run, fps=fps, speed=speed, **options)
    page = render_html(recorded).encode("utf-8")
    html = (page, "text/html; charset=utf-8")
    return {"/": html, "/index.html": html}, str(run.path)


def start_server(run_dir: str | os.PathLike, host: str = "127.0.0.1", port: int = 7000, *,
                 fps: float = 30.0, speed: float = 1.0, log: Callable[[str], None] | None = None,
                 max_frames: int = DEFAULT_MAX_FRAMES, **options) -> ViewerServer:
    """Build a run's replay page and serve it in a background thread; returns the
    :class:`ViewerServer` (call ``close()``). ``options`` as for
    :func:`~atrias_pin.viz.html.export_html` (``camera``, ``start``, ``end``, ``grf``...)."""
    files, _ = _viewer_files(run_dir, fps, speed, max_frames=max_frames, **options)
    return ViewerServer(files, host, port, log).start()


def serve(run_dir: str | os.PathLike, host: str = "127.0.0.1", port: int = 7000, *,
          fps: float = 30.0, speed: float = 1.0, out=None, max_frames: int = DEFAULT_MAX_FRAMES,
          **options) -> None:
    """Serve a run's replay page until Ctrl-C, printing the URL and the SSH tunnel recipe.

    Listens on 127.0.0.1 (this machine only) unless ``host`` says otherwise; ``port`` 7000 by
    default (:class:`PortInUseError` if taken). ``fps``/``speed``/``options`` as for
    :func:`~atrias_pin.viz.html.export_html`. ``out``: where to print (default stdout).
    """
    out = out if out is not None else sys.stdout
    files, run_name = _viewer_files(run_dir, fps, speed, max_frames=max_frames, **options)
    server = ViewerServer(files, host, port, log=lambda line: print(line, file=sys.stderr))
    print(access_instructions(host, server.port, run_name), file=out, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("viewer server stopped", file=out)
    finally:
        server.close()
