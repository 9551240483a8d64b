"""The view's web server: the page, ``/state``, ``/scene``, ``/control`` and a WebSocket.

One :class:`aiohttp.web.Application` in a daemon thread with its own asyncio
loop. Every call into the source (:mod:`.sources`) happens in that thread, so
the sources need no locks, but one: ``scene()`` runs in one worker thread beside it,
since a live run's scene holds every slider's stable range around the scene as it
is, a search of 1-3 s after a change on this project's machines, during which the
loop's thread would answer nothing (no frame, no ``/state``) to every other page
(``scene()`` only reads: the run's controller, a new object at each change, and the
guard's bounds cache, which has its own lock). One broadcast task calls ``source.frame()`` at
``frame_hz``, encodes the frame to JSON once, and hands the same text to every
open WebSocket; a page whose previous frame is still being sent skips this
one (frames are dropped, never queued: a slow tab cannot grow the server's
memory or delay the others). The haptic loop is in another process and never
waits for any of this.

Other web pages open in the same browser must not move the device: a request
that a browser sends on behalf of another site carries that site's ``Origin``,
and a ``POST /control`` or a WebSocket whose ``Origin`` is not this server's
is refused (403). Served on this machine only, a request whose ``Host`` is not
a name of this machine is refused too: a site that rebinds its own name to
127.0.0.1 (DNS rebinding) would otherwise be "same-origin". Scripts (curl,
Python) send no ``Origin`` and are served.

The socket is bound in the caller's thread by :meth:`ViewServer.start`, before
anything else happens, so that ``hapticlab run --view`` can refuse a port in
use before it touches the device.
"""

from __future__ import annotations

import asyncio
import errno
import ipaddress
import json
import logging
import socket
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError

from ..errors import HapticlabError, ParameterError

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
CONTENT_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css",
                 ".md": "text/markdown", "": "text/plain"}
FRAME_HZ_BOUNDS = (1.0, 240.0)


def _encode(obj: Any) -> str:
    # strict JSON: the sources send NaN as None already; a NaN left over is a bug that
    # must show as an error, not as a number the page would parse wrongly
    return json.dumps(obj, allow_nan=False, separators=(",", ":"))


def _static_files() -> dict[str, tuple[bytes, str]]:
    """Every file under ``static/`` by its path there, read once (they are small)."""
    files: dict[str, tuple[bytes, str]] = {}

    def walk(node, prefix: str) -> None:
        for child in node.iterdir():
            name = prefix + child.name
            if child.is_dir():
                walk(child, name + "/")
            elif child.is_file():
                suffix = "." + child.name.rsplit(".", 1)[1] if "." in child.name else ""
                files[name] = (child.read_bytes(),
                               CONTENT_TYPES.get(suffix, "application/octet-stream"))

    walk(resources.files("hapticlab.view") / "static", "")
    return files


def is_local(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (loopback: 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host_name(netloc: str) -> str | None:
    """The host of a ``Host`` header or an origin's ``host:port`` (None if malformed)."""
    try:
        return urlsplit(f"//{netloc}").hostname
    except ValueError:  # "[bad": an unclosed IPv6 bracket
        return None


def _origin(scheme: str, netloc: str) -> tuple[str, str, int] | None:
    """An origin as RFC 6454 compares it: ``(scheme, host, port)``, the port made explicit
    (80 for http, 443 for https); None if malformed.

    All three must match: a page on another port of 127.0.0.1 (another local server, a
    developer's web app) is another site, which a comparison of host names alone would
    let drive the device.
    """
    try:
        parts = urlsplit(f"{scheme}://{netloc}")
        port = parts.port
    except ValueError:  # an unclosed IPv6 bracket, a port that is not a number or > 65535
        return None
    if parts.hostname is None:
        return None
    default = {"http": 80, "https": 443}.get(scheme.lower())
    port = default if port is None else port
    if port is None:
        return None
    return scheme.lower(), parts.hostname.lower(), port


def same_origin(origin: str, host: str) -> bool:
    """Whether a request's ``Origin`` header is this server's own origin: ``http`` (the
    view serves nothing else), the ``Host`` the request was sent to, and its port."""
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username \
            or parts.password:
        return False  # an Origin is scheme://host[:port], nothing else
    theirs = _origin(parts.scheme, parts.netloc)
    ours = _origin("http", host)
    return theirs is not None and theirs == ours


class _QuietLog:
    """aiohttp's server logger as one line, never a traceback on the user's terminal.

    A request that is not HTTP (no ``Host`` in HTTP/1.1, a malformed request line) is
    the client's mistake: aiohttp answers it 400 with the reason and this logs nothing.
    Anything else (a bug of ours) is one line on stderr, naming the exception.
    """

    def exception(self, msg, *args, exc_info=None, **kw) -> None:
        self._one_line(msg, args, exc_info)

    error = exception

    def _one_line(self, msg, args, exc_info) -> None:
        if isinstance(exc_info, HttpProcessingError) and 400 <= (exc_info.code or 400) < 500:
            return
        try:
            text = msg % args
        except (TypeError, ValueError):
            text = str(msg)
        print(f"view: {text}: {exc_info!r}" if exc_info is not None else f"view: {text}",
              file=sys.stderr, flush=True)

    def debug(self, *args, **kw) -> None:
        pass

    info = warning = debug

    def isEnabledFor(self, level: int) -> bool:  # noqa: N802 - logging's name
        return level >= logging.ERROR


def _is_address(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def _good_id(ident: Any) -> bool:
    """A message's ``id``, echoed in its reply: null, a whole number or a short string."""
    if ident is None:
        return True
    if isinstance(ident, bool):
        return False
    if isinstance(ident, int):
        return abs(ident) < 2**53  # a JSON number every reader parses exactly
    return isinstance(ident, str) and len(ident) <= 100


def parse_message(data: bytes | str) -> Any:
    """A control message from JSON text; :class:`ParameterError` with the reason if it is
    not one (not UTF-8, not JSON, nested too deep, a number too long to read)."""
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError:
            raise ParameterError("the message is not UTF-8 text") from None
    try:
        return json.loads(data)
    except json.JSONDecodeError as err:
        raise ParameterError(f"the message is not JSON ({err})") from None
    except (ValueError, RecursionError) as err:  # 5000 digits; 100,000 nested brackets
        raise ParameterError(f"the message cannot be read ({type(err).__name__}: a number "
                             "too long, or nesting too deep)") from None


class ViewServer:
    """Serve ``source`` (a :class:`.sources.LiveSource` or :class:`.sources.RecordingSource`)
    on ``host:port``; port 0 takes any free one (:attr:`port` says which)."""

    def __init__(self, source, host: str = "127.0.0.1", port: int = 8050,
                 frame_hz: float = 60.0) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ParameterError(f"--port {port!r} is not allowed: must be a whole number from "
                                 "0 to 65535 (0: any free port)")
        lo, hi = FRAME_HZ_BOUNDS
        if isinstance(frame_hz, bool) or not isinstance(frame_hz, int | float) \
                or not lo <= frame_hz <= hi:
            raise ParameterError(f"--frame-rate {frame_hz!r} is not allowed: must be from "
                                 f"{lo:g} to {hi:g} Hz")
        if not isinstance(host, str) or not host:
            raise ParameterError(f"--host {host!r} is not allowed: must be a host name or an "
                                 "address")
        self.source = source
        self.host = host
        self.port = port
        self.frame_hz = float(frame_hz)
        self.url: str | None = None
        self.frames_sent = 0
        self.frames_skipped = 0
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._clients: dict[web.WebSocketResponse, asyncio.Task | None] = {}
        self._waiting: dict[web.WebSocketResponse, dict[str, str]] = {}
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._ended_sent = False
        self._stopping: asyncio.Event | None = None
        #: the one thread ``source.scene()`` runs in (the module docstring)
        self._scene_thread: ThreadPoolExecutor | None = None
        self._files = _static_files()
        #: the names a request's Host may give (an address literal is always accepted)
        self._names = {"localhost", host.lower(), socket.gethostname().lower(),
                       socket.getfqdn().lower()}

    # -- life cycle -------------------------------------------------------------------
    def start(self) -> str:
        """Bind (here, now: a port in use raises HapticlabError), then serve from a daemon
        thread; return the page's URL."""
        if self._thread is not None:
            raise HapticlabError("this ViewServer was started already")
        self._sock = self._bind()
        self.port = self._sock.getsockname()[1]
        shown = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"http://{shown}:{self.port}/"
        self._thread = threading.Thread(target=self._serve, name="hapticlab-view",
                                        daemon=True)
        self._thread.start()
        self._ready.wait(30.0)
        if self._error is not None or not self._ready.is_set():
            self._sock.close()
            raise HapticlabError(f"the view server did not start: {self._error!r}")
        return self.url

    def _bind(self) -> socket.socket:
        where = f"--port {self.port}: {self.host}:{self.port}"
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_STREAM,
                                       flags=socket.AI_PASSIVE)
        except socket.gaierror as err:
            raise HapticlabError(f"--host {self.host!r} is not allowed: it does not resolve "
                                 f"to an address ({err.strerror})") from None
        # localhost may resolve to ::1 first; the page's URL names host as given
        family, kind, proto, _, address = sorted(infos, key=lambda i: i[0] != socket.AF_INET)[0]
        sock = socket.socket(family, kind, proto)
        try:
            # SO_REUSEADDR lets a restarted view take a port whose old connections linger
            # in TIME_WAIT; on Linux it never lets two listeners share a port
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(address)
            sock.listen(64)
        except OSError as err:
            sock.close()
            if err.errno == errno.EADDRINUSE:
                raise HapticlabError(f"{where} is in use ({err.strerror}); choose another "
                                     "port, or 0 for any free one") from None
            if err.errno == errno.EADDRNOTAVAIL:
                raise HapticlabError(f"--host {self.host!r} is not an address of this machine "
                                     f"({err.strerror})") from None
            raise HapticlabError(f"{where} cannot be served: {err.strerror or err}") from None
        sock.setblocking(False)
        return sock

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._main())
        except BaseException as err:  # reported by start(), or ends the thread quietly
            self._error = err
            self._ready.set()
        finally:
            loop.close()

    @web.middleware
    async def _same_origin(self, request: web.Request, handler):
        """Refuse requests made by other sites' pages (see the module docstring)."""
        host = request.host
        name = _host_name(host)
        # an address cannot be rebound; a name must be one this machine answers to
        if name is None or not (_is_address(name) or name in self._names):
            return web.Response(status=403, text=f"Host {host!r} is not a name of this "
                                                 "machine: open the view by its address")
        origin = request.headers.get("Origin")
        if request.path in ("/control", "/ws") and origin is not None:
            if not same_origin(origin, host):
                return web.Response(status=403, text=f"a page from {origin!r} may not control "
                                                     "this view: open it from the view's own "
                                                     "address")
        return await handler(request)

    async def _main(self) -> None:
        app = web.Application(middlewares=[self._same_origin])
        app.router.add_get("/", self._page)
        app.router.add_get("/state", self._state)
        app.router.add_get("/scene", self._scene)
        app.router.add_post("/control", self._control)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/static/{name:.+}", self._static)
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0,
                               logger=_QuietLog())
        self._scene_thread = ThreadPoolExecutor(1, thread_name_prefix="view-scene")
        await runner.setup()
        site = web.SockSite(runner, self._sock)
        await site.start()
        self._stopping = asyncio.Event()
        broadcast = asyncio.create_task(self._broadcast())
        # the first page's scene searched now, while the run starts: a live run's bounds
        # are cached per scene (stability_guard.SceneBounds), so that page finds them
        # made, or being made (the scene thread serves one call at a time)
        self._scene_thread.submit(self._first_scene)
        self._ready.set()
        await self._stopping.wait()
        broadcast.cancel()
        if self.source.ended and not self._ended_sent:  # the run ended since the last frame
            self._ended_sent = True
            text = _encode({"type": "ended", "summary": self.source.summary})
            for ws in list(self._clients):
                await self._send(ws, text)
        for ws in list(self._clients):
            await ws.close()
        await runner.cleanup()
        # a search under way ends on its own (seconds at most); nothing waits for it
        self._scene_thread.shutdown(wait=False, cancel_futures=True)

    def stop(self) -> None:
        """Close every WebSocket and the listening socket; end the thread."""
        if self._thread is None or self._loop is None:
            return
        if self._stopping is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._stopping.set)
        self._thread.join(10.0)
        self._thread = None

    def __enter__(self) -> ViewServer:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the broadcast ----------------------------------------------------------------
    async def _broadcast(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.frame_hz
        next_at = loop.time()
        history_version = self.source.history_version
        while True:
            next_at += period
            delay = next_at - loop.time()
            if delay < -period:  # fell behind (a busy machine): do not race to catch up
                next_at = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))
            try:
                if self.source.history_version != history_version:
                    history_version = self.source.history_version
                    self._send_all(_encode(self.source.history()), force=True, kind="history")
                frame = self.source.frame()
                if frame is not None:
                    self._send_all(_encode(frame))
                if self.source.ended and not self._ended_sent:
                    self._ended_sent = True
                    self._send_all(_encode({"type": "ended", "summary": self.source.summary}),
                                   force=True, kind="ended")
            except Exception as err:  # noqa: BLE001 - a bug must not end the stream silently
                self._send_all(_encode({"type": "reply", "id": None, "ok": False,
                                        "error": f"the view could not make a frame: {err!r}"}),
                               force=True, kind="error")
                await asyncio.sleep(1.0)

    def _send_all(self, text: str, force: bool = False, kind: str = "frame") -> None:
        """Send ``text`` to every page. A page still busy with its previous message skips a
        frame; a ``force`` d message (a history, the end, an error) waits instead, but only
        the newest of each ``kind``: nothing queues without bound behind a stalled page
        (aiohttp hands a whole message to the socket's buffer before it waits)."""
        for ws, task in list(self._clients.items()):
            if ws.closed:
                continue
            if task is not None and not task.done():
                if force:
                    self._waiting.setdefault(ws, {})[kind] = text
                else:
                    self.frames_skipped += 1
                continue
            self._start_send(ws, text)

    def _start_send(self, ws: web.WebSocketResponse, text: str) -> None:
        task = asyncio.create_task(self._send(ws, text))
        self._clients[ws] = task
        self.frames_sent += 1
        task.add_done_callback(lambda _task, ws=ws: self._after_send(ws))

    def _after_send(self, ws: web.WebSocketResponse) -> None:
        waiting = self._waiting.get(ws)
        if not waiting:
            return
        kind = next(iter(waiting))
        text = waiting.pop(kind)
        if ws in self._clients and not ws.closed:
            self._start_send(ws, text)

    @staticmethod
    async def _send(ws: web.WebSocketResponse, text: str) -> None:
        try:
            await ws.send_str(text)
        except (ConnectionError, RuntimeError):  # the page went away mid-send
            pass

    # -- handlers ---------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.Response:
        return self._file("index.html")

    async def _static(self, request: web.Request) -> web.Response:
        return self._file(request.match_info["name"])

    def _file(self, name: str) -> web.Response:
        if name not in self._files:
            return web.Response(status=404, text=f"no such file: {name}")
        body, kind = self._files[name]
        return web.Response(body=body, content_type=kind,
                            headers={"Cache-Control": "no-cache"})

    async def _state(self, request: web.Request) -> web.Response:
        return web.Response(text=_encode(self.source.state()), content_type="application/json")

    def _first_scene(self) -> None:
        """The scene made ahead of any page (:meth:`_main`); a failure is left for the
        page's own request to meet and say."""
        try:
            self.source.scene()
        except Exception:  # noqa: BLE001,S110 - the page's request reports it, once
            pass

    async def _scene_now(self) -> dict:
        """``source.scene()``, from the scene's own thread (the module docstring)."""
        return await asyncio.get_running_loop().run_in_executor(self._scene_thread,
                                                                self.source.scene)

    async def _scene(self, request: web.Request) -> web.Response:
        return web.Response(text=_encode(await self._scene_now()),
                            content_type="application/json")

    async def _control(self, request: web.Request) -> web.Response:
        try:
            msg = parse_message(await request.read())
        except ParameterError as err:
            return self._json({"ok": False, "error": f"the request body: {err}"}, 400)
        reply = self.apply(msg)
        return self._json(reply, 200 if reply["ok"] else 400)

    @staticmethod
    def _json(obj: dict, status: int) -> web.Response:
        return web.Response(text=_encode(obj), status=status, content_type="application/json")

    def apply(self, msg: Any) -> dict:
        """One control message through the source: its reply, or ``ok: false`` and the
        sentence saying why nothing changed."""
        if isinstance(msg, dict) and not _good_id(msg.get("id")):
            return {"ok": False, "error": f'"id" = {msg.get("id")!r} is not allowed: must be a '
                                          "whole number, a string of at most 100 characters, "
                                          "or null; nothing changed"}
        try:
            reply = self.source.control(msg)
        except HapticlabError as err:
            return {"ok": False, "error": str(err)}
        except Exception as err:  # noqa: BLE001 - never a traceback on the server's stderr
            return {"ok": False, "error": f"the message could not be applied ({err!r}); "
                                          "nothing changed"}
        return reply

    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        # no permessage-deflate: it would compress every frame once per page (the point of
        # encoding once), to save bytes that cost nothing on a lab's own machine or LAN
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=64 * 1024, compress=False)
        await ws.prepare(request)
        try:
            # the scene made before the page is a client: no frame reaches it first
            scene = await self._scene_now()
            self._clients[ws] = None
            await ws.send_str(_encode({"type": "scene", **scene}))
            await ws.send_str(_encode(self.source.history()))
            if self._ended_sent:
                await ws.send_str(_encode({"type": "ended", "summary": self.source.summary}))
            async for raw in ws:
                if raw.type != WSMsgType.TEXT:
                    continue
                await self._on_message(ws, raw.data)
        except (ConnectionError, RuntimeError, asyncio.CancelledError):
            pass
        finally:
            self._clients.pop(ws, None)
            self._waiting.pop(ws, None)
        return ws

    async def _on_message(self, ws: web.WebSocketResponse, text: str) -> None:
        try:
            msg = parse_message(text)
        except ParameterError as err:
            msg, reply = None, {"ok": False, "error": str(err)}
        else:
            reply = self.apply(msg)
        ident = msg.get("id") if isinstance(msg, dict) else None
        if not _good_id(ident):
            ident = None  # apply() refused the message for it
        if ident is not None or not reply["ok"]:
            try:
                await ws.send_str(_encode({"type": "reply", "id": ident, "error": None, **reply}))
            except (ConnectionError, RuntimeError):
                pass
