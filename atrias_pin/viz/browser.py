"""Headless Chromium captures of a viewer page, over the DevTools protocol (for tests and docs).

:func:`capture_replay` opens a replay page (a file:// path of an exported HTML or an http:// URL of
the viewer server) in headless Chromium, waits until the scene is loaded and the animation plays,
and returns screenshots with the animation times they show. The browser runs with no network
services (``--disable-background-networking`` ...) and a fresh profile that is removed afterwards.
Debian package: ``chromium`` (``apt-get install -y chromium``).
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import AtriasRuntimeError

__all__ = ["CHROMIUM", "chromium_path", "Capture", "capture_replay", "BrowserError",
           "CHROMIUM_FLAGS"]

CHROMIUM = "/usr/bin/chromium"

#: Flags of every launch: headless, no sandbox (root in CI), no GPU, no network services.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--no-first-run", "--disable-component-update", "--disable-sync",
                  "--disable-quic", "--disable-default-apps", "--disable-extensions",
                  "--mute-audio", "--hide-scrollbars")


class BrowserError(AtriasRuntimeError):
    """Chromium could not be started, or the page did not load or play in time."""


def chromium_path() -> str | None:
    """Path of the Chromium executable (``/usr/bin/chromium``, or ``chromium`` on PATH), or None."""
    if os.access(CHROMIUM, os.X_OK):
        return CHROMIUM
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class Capture:
    """Screenshots of a replay page (RGB arrays, height x width x 3).

    ``first`` and ``second``: taken while the animation plays, ``interval_s`` of wall time apart,
    at animation times ``times`` (s of playback, ``viewer.animator.time``); ``still`` and
    ``background``: the animation paused at ``times[0]``, with and without the robot (``world/robot``
    hidden), so ``robot_mask()`` is where the robot is drawn. ``playing`` says the animator played
    at both shots; ``replay`` is the page's ``window.atriasReplay``; ``console`` its console errors.
    ``network_probe``: what a ``fetch`` from the page gave (result text, console messages), to
    check that the page's Content-Security-Policy refuses connections.
    """

    first: np.ndarray
    second: np.ndarray
    still: np.ndarray
    background: np.ndarray
    times: tuple[float, float]
    playing: tuple[bool, bool]
    replay: dict
    console: list = field(default_factory=list)
    network_probe: tuple[str, list] = ("", [])

    def robot_mask(self, tolerance: int = 12) -> np.ndarray:
        """Pixels where the robot changes the image (max channel difference > ``tolerance``)."""
        return _diff(self.still, self.background) > tolerance

    def moved_mask(self, tolerance: int = 12) -> np.ndarray:
        """Pixels that changed between the two playing screenshots."""
        return _diff(self.first, self.second) > tolerance

    def save(self, directory: str | os.PathLike) -> None:
        """Write the four screenshots as PNG files into ``directory``."""
        from PIL import Image

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        for name in ("first", "second", "still", "background"):
            Image.fromarray(getattr(self, name)).save(d / f"{name}.png")


def _diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2)


def _png_to_array(data: str) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))


class _Session:
    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.console: list = []

    async def call(self, method: str, timeout: float = 20.0, **params):
        self.next_id += 1
        my_id = self.next_id
        await self.ws.write_message(json.dumps({"id": my_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BrowserError(f"DevTools call {method} got no answer in {timeout:g} s")
            msg = await asyncio.wait_for(self.ws.read_message(), remaining)
            if msg is None:
                raise BrowserError(f"DevTools connection closed during {method}")
            reply = json.loads(msg)
            if reply.get("id") == my_id:
                if "error" in reply:
                    raise BrowserError(f"DevTools {method} failed: {reply['error']}")
                return reply.get("result", {})
            if reply.get("method") == "Runtime.exceptionThrown":
                self.console.append(reply["params"]["exceptionDetails"].get("text", ""))
            elif reply.get("method") == "Log.entryAdded" and \
                    reply["params"]["entry"].get("level") == "error":
                self.console.append(reply["params"]["entry"].get("text", ""))
            elif reply.get("method") == "Runtime.consoleAPICalled" and \
                    reply["params"].get("type") == "error":
                self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                             for a in reply["params"].get("args", [])))

    async def evaluate(self, expression: str):
        result = await self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                                 awaitPromise=True)
        if "exceptionDetails" in result:
            raise BrowserError(f"page script {expression!r} raised "
                               f"{result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    async def screenshot(self) -> np.ndarray:
        return _png_to_array((await self.call("Page.captureScreenshot", format="png"))["data"])


_STATE = ("(function(){var a = viewer.animator; return {time: a.time, playing: a.playing,"
          " duration: a.duration};})()")


async def _capture(ws_url: str, interval_s: float, start_after_s: float, timeout_s: float,
                   window: tuple[int, int], hide_info: bool) -> Capture:
    from tornado.websocket import websocket_connect

    ws = await websocket_connect(ws_url, max_message_size=256 * 1024 * 1024)
    try:
        s = _Session(ws)
        await s.call("Page.enable")
        await s.call("Runtime.enable")
        await s.call("Log.enable")
        await s.call("Emulation.setDeviceMetricsOverride", width=int(window[0]),
                     height=int(window[1]), deviceScaleFactor=1, mobile=False)
        deadline = time.monotonic() + timeout_s
        while not await s.evaluate("!!(window.atriasReplay && window.atriasReplay.loaded"
                                   " && window.viewer && viewer.animator.actions.length > 0)"):
            if time.monotonic() > deadline:
                raise BrowserError(f"the replay did not load within {timeout_s:g} s "
                                   f"(console: {s.console})")
            await asyncio.sleep(0.1)
        if hide_info:  # the time read-out changes every frame; keep it out of the pixel checks
            await s.evaluate("document.getElementById('atrias-info').style.display = 'none'")
        state = await s.evaluate(_STATE)
        while state["time"] < start_after_s and state["playing"]:
            if time.monotonic() > deadline:
                break
            await asyncio.sleep(0.05)
            state = await s.evaluate(_STATE)
        first = await s.screenshot()
        state1 = await s.evaluate(_STATE)
        await asyncio.sleep(interval_s)
        second = await s.screenshot()
        state2 = await s.evaluate(_STATE)
        # paused stills at the first shot's time, with and without the robot
        await s.evaluate(f"viewer.animator.pause(); viewer.animator.seek({state1['time']});"
                         " viewer.set_dirty(); true")
        await asyncio.sleep(0.2)
        still = await s.screenshot()
        await s.evaluate("viewer.scene_tree.find(['meshcat', 'world', 'robot']).object.visible"
                         " = false; viewer.set_dirty(); true")
        await asyncio.sleep(0.2)
        background = await s.screenshot()
        replay = await s.evaluate("window.atriasReplay")
        # network probe: the page tries to fetch from the origin's host; its CSP must refuse
        errors = list(s.console)
        probe = await s.evaluate(
            "fetch(location.protocol === 'file:' ? 'http://127.0.0.1:9/probe' : '/probe')"
            ".then(function () { return 'fetched'; }, function (e) { return 'refused: ' + e; })")
        await asyncio.sleep(0.2)
        await s.evaluate("true")
        return Capture(first, second, still, background, (state1["time"], state2["time"]),
                       (bool(state1["playing"]), bool(state2["playing"])), replay, errors,
                       (str(probe), s.console[len(errors):]))
    finally:
        ws.close()


def capture_replay(url: str, *, interval_s: float = 1.0, start_after_s: float = 0.3,
                   window: tuple[int, int] = (800, 600), timeout_s: float = 25.0,
                   hide_info: bool = True, chromium: str | None = None) -> Capture:
    """Open ``url`` (a replay page: ``file:///...animation.html`` or ``http://127.0.0.1:7000/``) in
    headless Chromium and take the :class:`Capture` screenshots, ``interval_s`` apart, the first
    once the animation has played ``start_after_s`` (s). ``hide_info`` hides the page's text
    overlay (run name, time), which changes every frame.

    Raises :class:`BrowserError` if Chromium is missing or the page does not load and play within
    ``timeout_s`` (s).
    """
    exe = chromium or chromium_path()
    if exe is None:
        raise BrowserError(f"no Chromium at {CHROMIUM} or on PATH (Debian: apt-get install -y chromium)")
    profile = tempfile.mkdtemp(prefix="atrias-chromium-")
    args = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
            f"--window-size={window[0]},{window[1]}", url]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout_s
        port_file = Path(profile) / "DevToolsActivePort"
        while not (port_file.is_file() and len(port_file.read_text().split()) >= 2):
            if proc.poll() is not None:
                raise BrowserError(f"chromium exited with code {proc.returncode} at start")
            if time.monotonic() > deadline:
                raise BrowserError("chromium did not open its DevTools port in time")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        ws_url = None
        while ws_url is None:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as resp:
                targets = json.loads(resp.read().decode())
            pages = [t for t in targets if t.get("type") == "page" and t.get("url", "") != "about:blank"]
            if pages:
                ws_url = pages[0]["webSocketDebuggerUrl"]
            elif time.monotonic() > deadline:
                raise BrowserError(f"chromium opened no page for {url!r}")
            else:
                time.sleep(0.1)
        remaining = max(deadline - time.monotonic(), 5.0)
        return asyncio.run(_capture(ws_url, interval_s, start_after_s, remaining, window,
                                    hide_info))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)
