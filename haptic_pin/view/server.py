"""Serving one HTML page on the loopback: a local HTTP server that answers ``/`` with the page and
nothing else (:func:`serve`), and the same in a daemon thread (:func:`serve_in_thread`).
"""

from __future__ import annotations

import http.server
import threading

__all__ = ["serve", "serve_in_thread"]


def serve(page: str, port: int = 0, host: str = "127.0.0.1") -> http.server.ThreadingHTTPServer:
    """A local HTTP server that serves ``page`` at ``/`` (and nothing else), on ``host`` only.

    Call ``serve_forever()`` on it (or run it in a thread) and ``shutdown()`` to stop; its URL is
    ``http://{host}:{server.server_port}/``.

    Args:
        page: the HTML text.
        port: the port (0: any free one).
        host: the address to listen on (the loopback by default).
    """
    body = page.encode("utf-8")

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 (http.server's name)
            if self.path not in ("/", "/index.html"):
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):  # quiet
            pass

    server = http.server.ThreadingHTTPServer((host, port), Handler)
    server.daemon_threads = True
    return server


def serve_in_thread(page: str, port: int = 0) -> tuple[http.server.ThreadingHTTPServer, str]:
    """:func:`serve` in a daemon thread: (the server, its URL)."""
    server = serve(page, port)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_port}/"
