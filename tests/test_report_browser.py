"""The HTML report in a real browser (Debian's chromium, headless): it renders, logs nothing to
the console, throws nothing and requests nothing but itself.

The browser is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``, no
websocket library needed); the page's own network, console and log events are recorded, so the
browser's background services (component updates and the like) do not blur the result.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from test_report_fixtures import shared_context, shared_html, shared_store  # noqa: F401

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None
)
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian package chromium)"),
]


class Browser:
    """A headless chromium spoken to over the DevTools pipe (fd 3 in, fd 4 out)."""

    def __init__(self, profile: Path) -> None:
        to_child, self._write = os.pipe()
        self._read, from_child = os.pipe()

        def as_fd_3_and_4() -> None:  # in the child: chromium reads fd 3, writes fd 4
            first, second = os.dup(to_child), os.dup(from_child)
            os.dup2(first, 3)
            os.dup2(second, 4)

        args = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-extensions",
            f"--user-data-dir={profile}",
            "--remote-debugging-pipe",
        ]
        self.proc = subprocess.Popen(
            args,
            pass_fds=(3, 4),
            preexec_fn=as_fd_3_and_4,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_child)
        os.close(from_child)
        self._buffer, self._id, self.events = b"", 0, []

    def _messages(self, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                yield json.loads(raw)
            ready, _, _ = select.select([self._read], [], [], 0.1)
            if ready:
                chunk = os.read(self._read, 1 << 20)
                if not chunk:
                    return
                self._buffer += chunk

    def send(self, method: str, session: str | None = None, **params: Any) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        for reply in self._messages(60.0):
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)
        raise TimeoutError(method)

    def wait_for(self, method: str, timeout_s: float = 60.0) -> None:
        if any(e.get("method") == method for e in self.events):
            return
        for event in self._messages(timeout_s):
            self.events.append(event)
            if event.get("method") == method:
                return
        raise TimeoutError(method)

    def settle(self, seconds: float) -> None:
        self.events.extend(self._messages(seconds))

    def close(self) -> None:
        try:
            os.write(self._write, json.dumps({"id": 0, "method": "Browser.close"}).encode() + b"\0")
            self.proc.wait(timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()
        finally:
            os.close(self._write)
            os.close(self._read)


def browse(page: Path, tmp_path: Path) -> dict[str, Any]:
    """Load ``page``; return its requests, console messages, errors, log entries, screenshot."""
    browser = Browser(tmp_path / "profile")
    try:
        target = browser.send("Target.createTarget", url="about:blank")["targetId"]
        session = browser.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Network", "Runtime", "Log", "Page"):
            browser.send(f"{domain}.enable", session)
        browser.send(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=1100,
            height=2400,
            deviceScaleFactor=1,
            mobile=False,
        )
        browser.send("Page.navigate", session, url=page.as_uri())
        browser.wait_for("Page.loadEventFired")
        browser.settle(1.0)
        shot = base64.b64decode(browser.send("Page.captureScreenshot", session)["data"])
        title = browser.send("Runtime.evaluate", session, expression="document.title")
        svgs = browser.send(
            "Runtime.evaluate", session, expression="document.querySelectorAll('svg').length"
        )
    finally:
        browser.close()
    mine = [e for e in browser.events if e.get("sessionId") == session]

    def params(name: str) -> list[dict]:
        return [e["params"] for e in mine if e.get("method") == name]

    requests = [p["request"]["url"] for p in params("Network.requestWillBeSent")]
    return {
        "requests": [u for u in requests if u != page.as_uri()],
        "console": [p["type"] for p in params("Runtime.consoleAPICalled")],
        "exceptions": params("Runtime.exceptionThrown"),
        "log": [p["entry"] for p in params("Log.entryAdded")],
        "screenshot": shot,
        "title": title["result"].get("value"),
        "svgs": svgs["result"].get("value"),
    }


def test_checker_catches_console_errors_exceptions_and_requests(tmp_path: Path) -> None:
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><head><link rel="stylesheet" href="https://fonts.example.invalid/x.css">'
        '</head><body><img src="http://example.invalid/x.png">'
        '<script>console.error("boom"); notDefined();</script></body></html>'
    )
    seen = browse(page, tmp_path)
    assert "https://fonts.example.invalid/x.css" in seen["requests"]
    assert "http://example.invalid/x.png" in seen["requests"]
    assert seen["console"] == ["error"]
    assert len(seen["exceptions"]) == 1


def test_report_renders_without_console_errors_or_requests(shared_html, tmp_path) -> None:  # noqa: F811
    from matplotlib.image import imread

    page = tmp_path / "report.html"
    page.write_text(shared_html, encoding="utf-8")
    seen = browse(page, tmp_path)
    assert seen["requests"] == []
    assert seen["console"] == [] and seen["exceptions"] == []
    assert [e for e in seen["log"] if e.get("level") in ("error", "warning")] == []
    assert seen["title"] == "Demo series (demo): aptmd report"
    assert seen["svgs"] == 9  # the model-against-measurement figure is one SVG per run
    shot = tmp_path / "shot.png"
    shot.write_bytes(seen["screenshot"])
    pixels = imread(shot)
    assert pixels.shape[:2] == (2400, 1100)
    assert 0.005 < (pixels[..., :3] < 0.5).mean() < 0.5
