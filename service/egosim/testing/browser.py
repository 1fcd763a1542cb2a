"""A real headless Chromium driven over the Chrome DevTools Protocol (its websocket; no selenium), and `egosim
serve` in a process of its own: for the dashboard's browser tests (tests/dashboard), its screenshot script
(scripts/dashboard_screenshots.py) and its first-paint bench (bench/bench_dashboard.py)."""

from __future__ import annotations

import base64
import itertools
import json
import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

from egosim.testing.services import egosim_command, free_port

#: --enable-unsafe-swiftshader: WebGL (the 3D playback) in software, as headless Chromium has no GPU
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--window-size=1280,800", "--remote-debugging-port=0",
]


class BrowserUnavailable(RuntimeError):
    pass


class JsError(AssertionError):
    pass


class Page:
    """One browser tab, driven with CDP commands over its websocket (synchronous: one command at a time)."""

    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self._stack = ExitStack()
        self.ws = self._stack.enter_context(connect(ws_url, max_size=64 * 1024 * 1024, open_timeout=10))
        self.ids = itertools.count(1)
        self.events: list[dict] = []
        self.send("Page.enable")
        self.send("Runtime.enable")
        self.send("Log.enable")  # CSP violations and other browser complaints arrive as Log entries

    def send(self, method: str, **params) -> dict:
        msg_id = next(self.ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=30))
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)  # console messages, exceptions, load events: kept for diagnosis

    def eval(self, expression: str):
        result = self.send("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise JsError(f"{expression!r}: {result['exceptionDetails'].get('exception', {}).get('description')}")
        return result["result"].get("value")

    def goto(self, url: str) -> None:
        self.send("Page.navigate", url=url)
        self.wait_for("document.readyState === 'complete'")

    def wait_for(self, expression: str, timeout: float = 30.0):
        """Poll a JS expression until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.eval(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {expression!r}; page text: {self.text()[:1500]!r}; "
                                     f"console: {self.console()[-10:]}")
            time.sleep(0.1)

    def text(self, selector: str = "body") -> str:
        return self.eval(f"document.querySelector({json.dumps(selector)})?.innerText ?? ''")

    def type_into(self, selector: str, text: str) -> None:
        """Focus the field and type as a user would (Input.insertText), replacing what was there."""
        self.eval(f"(e => {{ e.focus(); e.select?.(); }})(document.querySelector({json.dumps(selector)}))")
        self.send("Input.insertText", text=text)

    def click(self, selector: str) -> None:
        """A real mouse click in the middle of the element (scrolled into view first)."""
        box = self.wait_for(
            f"(e => {{ if (!e) return null; e.scrollIntoView({{block: 'center'}}); const r = e.getBoundingClientRect();"
            f" return r.width && r.height ? [r.x + r.width / 2, r.y + r.height / 2] : null; }})"
            f"(document.querySelector({json.dumps(selector)}))")
        for kind in ("mousePressed", "mouseReleased"):
            self.send("Input.dispatchMouseEvent", type=kind, x=box[0], y=box[1], button="left", clickCount=1)

    def set_file(self, selector: str, path: Path) -> None:
        root = self.send("DOM.getDocument")["root"]["nodeId"]
        node = self.send("DOM.querySelector", nodeId=root, selector=selector)["nodeId"]
        assert node, f"no {selector} on the page"
        self.send("DOM.setFileInputFiles", nodeId=node, files=[str(path)])

    def screenshot(self, path: Path) -> Path:
        data = self.send("Page.captureScreenshot", format="png", captureBeyondViewport=True)["data"]
        path.write_bytes(base64.b64decode(data))
        return path

    def console(self) -> list[str]:
        out = []
        for e in self.events:
            if e.get("method") == "Runtime.consoleAPICalled":
                out.append(" ".join(str(a.get("value", a.get("description", ""))) for a in e["params"]["args"]))
            elif e.get("method") == "Runtime.exceptionThrown":
                out.append("EXCEPTION " + e["params"]["exceptionDetails"].get("exception", {}).get("description", ""))
        return out

    def problems(self) -> list[str]:
        """Uncaught exceptions, console errors and browser errors (a refused CSP load, say) seen so far. Failed
        HTTP answers are left out: the dashboard shows those on purpose."""
        self.eval("0")  # drain events that arrived since the last command
        out = []
        for e in self.events:
            method, params = e.get("method"), e.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append(params["exceptionDetails"].get("exception", {}).get("description", "exception"))
            elif method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
                out.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params["args"]))
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error" and params["entry"]["source"] != "network":
                out.append(params["entry"]["text"])
        return out

    def unlabelled_controls(self) -> list[str]:
        """Form controls on the page without an accessible name (label, aria-label or aria-labelledby)."""
        return self.eval("""[...document.querySelectorAll('input, select, textarea, button')]
            .filter(e => !(e.labels && e.labels.length) && !e.getAttribute('aria-label')
                         && !e.getAttribute('aria-labelledby') && !(e.tagName === 'BUTTON' && e.innerText.trim()))
            .map(e => e.outerHTML.slice(0, 120))""")

    def close(self) -> None:
        self._stack.close()


def find_chromium() -> str | None:
    """EGOSIM_CHROMIUM (a name or path) when set, else Debian's `chromium` or another Chrome on PATH."""
    wanted = os.environ.get("EGOSIM_CHROMIUM")
    for name in [wanted] if wanted else ["chromium", "chromium-browser", "google-chrome"]:
        if path := shutil.which(name):
            return path
    return None


@contextmanager
def chromium(profile: Path, binary: str | None = None) -> Iterator[str]:
    """A headless Chromium with its profile in `profile`; yields the HTTP address of its DevTools endpoint."""
    binary = binary or find_chromium()
    if binary is None:
        raise BrowserUnavailable(f"Chromium ({os.environ.get('EGOSIM_CHROMIUM') or 'chromium'}) is not installed: "
                                 "apt-get install chromium, or set EGOSIM_CHROMIUM to a Chrome binary")
    proc = subprocess.Popen([binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = profile / "DevToolsActivePort"  # Chromium writes the port it picked here
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise BrowserUnavailable(f"Chromium ({binary}) did not start its DevTools endpoint")
            time.sleep(0.1)
        yield f"http://127.0.0.1:{port_file.read_text().split()[0]}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextmanager
def tab(devtools: str, width: int = 1280, height: int = 800) -> Iterator[Page]:
    """A fresh tab (its own sessionStorage) with a `width` × `height` viewport, closed afterwards."""
    target = httpx.put(f"{devtools}/json/new?about:blank", timeout=10).json()
    page = Page(target["webSocketDebuggerUrl"])
    try:
        page.send("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        yield page
    finally:
        page.close()
        httpx.get(f"{devtools}/json/close/{target['id']}", timeout=10)


@dataclass
class Served:
    url: str
    key: str
    env: dict[str, str]

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers={"X-API-Key": self.key}, timeout=60)


@contextmanager
def serve(data_dir: Path, extra_env: dict[str, str] | None = None) -> Iterator[Served]:
    """`egosim serve` in its own process: SQLite under `data_dir`, in-process worker, a free port, one lab key."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")}
    env |= {"EGOSIM_DATA_DIR": str(data_dir), "EGOSIM_HEARTBEAT_S": "0.5", **(extra_env or {})}
    cli = egosim_command()
    created = subprocess.run([*cli, "keys", "create", "--lab", "test"], env=env, capture_output=True, text=True,
                             timeout=60, check=True)
    key = created.stdout.strip().splitlines()[-1]
    port = free_port()
    with open(data_dir / "serve.log", "wb") as log:
        proc = subprocess.Popen([*cli, "serve", "--port", str(port), "--log-level", "warning"], env=env,
                                stdout=log, stderr=subprocess.STDOUT)
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    if httpx.get(f"{url}/healthz", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"egosim serve did not come up: {(data_dir / 'serve.log').read_text()[-2000:]}")
                time.sleep(0.2)
            yield Served(url, key, env)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def wait_for_job(client: httpx.Client, job_id: str, timeout: float = 600.0) -> dict:
    deadline = time.monotonic() + timeout
    while (job := client.get(f"/api/v1/jobs/{job_id}").json())["status"] in ("queued", "running"):
        if time.monotonic() > deadline:
            raise TimeoutError(f"job {job_id} did not finish in {timeout} s: {job}")
        time.sleep(0.2)
    return job


def enter_key(page: Page, key: str) -> None:
    page.wait_for("!!document.querySelector('#api-key')")
    page.type_into("#api-key", key)
    page.click("#key-form button[type=submit]")
    page.wait_for(f"document.querySelector('#key-status').innerText.includes({json.dumps(key[:12])})")
