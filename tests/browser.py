"""Opens a local HTML page in headless Chromium through the DevTools protocol (CDP over
a websocket, `websocket-client`), collects the errors the page raised, measures its
images and takes a full-page screenshot.

Chromium is Debian's ``chromium`` package (``.ci/run`` installs it). Without it the
report tests skip, unless ``GNSSINS_REQUIRE_BROWSER=1`` (set by ``.ci/run``) makes them
fail instead.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def chromium() -> str:
    """The browser's path, or skip (fail under GNSSINS_REQUIRE_BROWSER=1)."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("GNSSINS_REQUIRE_BROWSER") == "1":
        pytest.fail("chromium is not installed (GNSSINS_REQUIRE_BROWSER=1)")
    pytest.skip("chromium is not installed")


@dataclass(frozen=True)
class PageLoad:
    """What the browser saw."""

    title: str
    #: Exceptions thrown by scripts and console/log entries of level "error".
    errors: list[str]
    #: Per <img>: natural width, natural height, rendered width, rendered height, complete.
    images: list[dict[str, Any]]
    #: URLs the page requested (data: URIs excluded).
    requests: list[str]
    screenshot: Path


class _Cdp:
    def __init__(self, ws_url: str) -> None:
        import websocket

        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method: str, timeout: float = 30.0) -> dict[str, Any]:
        end = time.monotonic() + timeout
        for e in self.events:
            if e.get("method") == method:
                return e
        while time.monotonic() < end:
            e = json.loads(self.ws.recv())
            self.events.append(e)
            if e.get("method") == method:
                return e
        raise TimeoutError(method)


def load_page(page: Path, screenshot: Path, width: int = 1280) -> PageLoad:
    """Loads ``page`` (a local file) and returns what happened; the screenshot of the
    whole page goes to ``screenshot``."""
    exe = chromium()
    profile = Path(tempfile.mkdtemp(prefix="gnssins-chromium-"))
    proc = subprocess.Popen(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--remote-debugging-port=0",
            f"--user-data-dir={profile}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        port_file = profile / "DevToolsActivePort"
        end = time.monotonic() + 60.0
        while not (port_file.exists() and len(port_file.read_text().splitlines()) >= 2):
            if proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError(f"chromium did not start (exit {proc.poll()})")
            time.sleep(0.1)
        port, path = port_file.read_text().splitlines()[:2]
        cdp = _Cdp(f"ws://127.0.0.1:{port}{path}")
        target = cdp.call("Target.createTarget", url="about:blank")["targetId"]
        s = cdp.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            cdp.call(f"{domain}.enable", s)
        cdp.call(
            "Emulation.setDeviceMetricsOverride",
            s,
            width=width,
            height=900,
            deviceScaleFactor=1,
            mobile=False,
        )
        cdp.call("Page.navigate", s, url=page.resolve().as_uri())
        cdp.wait_for("Page.loadEventFired")
        images = cdp.call(
            "Runtime.evaluate",
            s,
            returnByValue=True,
            expression=(
                "Array.from(document.images).map(i => ({natural_w: i.naturalWidth, "
                "natural_h: i.naturalHeight, w: i.getBoundingClientRect().width, "
                "h: i.getBoundingClientRect().height, complete: i.complete, alt: i.alt}))"
            ),
        )["result"]["value"]
        title = cdp.call("Runtime.evaluate", s, expression="document.title", returnByValue=True)
        metrics = cdp.call("Page.getLayoutMetrics", s)["cssContentSize"]
        shot = cdp.call(
            "Page.captureScreenshot",
            s,
            format="png",
            captureBeyondViewport=True,
            clip={"x": 0, "y": 0, "width": width, "height": metrics["height"], "scale": 1},
        )
        screenshot.write_bytes(base64.b64decode(shot["data"]))
        errors, requests = [], []
        for e in cdp.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                errors.append(p["exceptionDetails"].get("text", "exception"))
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                errors.append(p["entry"]["text"])
            elif m == "Runtime.consoleAPICalled" and p.get("type") == "error":
                errors.append(" ".join(str(a.get("value")) for a in p.get("args", [])))
            elif m == "Network.loadingFailed":
                errors.append(f"load failed: {p.get('errorText')}")
            elif m == "Network.requestWillBeSent":
                url = p["request"]["url"]
                if not url.startswith("data:"):
                    requests.append(url)
        cdp.call("Browser.close")
        return PageLoad(
            title=title["result"]["value"],
            errors=errors,
            images=images,
            requests=requests,
            screenshot=screenshot,
        )
    finally:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)
