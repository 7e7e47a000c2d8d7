"""The report as a person sees it: opened in headless Chromium, checked, and photographed section by section.

:func:`inspect_page` starts Debian's ``chromium`` (installed by ``make``'s bootstrap, like
ngspice) headless and drives it over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
the browser reads commands on its file descriptor 3 and answers on 4, each message JSON ended by
a NUL byte; nothing to install beyond the browser, no port opened). It loads the page from disk,
waits for every image, and returns a :class:`PageInspection`: what the browser logged (console
messages, failed loads, script errors), the images that did not decode, the links that lead
nowhere, the sections (``<h2>``) and whether the contents list links each, the text of every table
cell, and a screenshot of each section. :meth:`PageInspection.problems` lists in words what a
reader would trip over, Python reprs in tables among them.
"""
from __future__ import annotations

import base64
import fcntl
import json
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

__all__ = ["BrowserMissing", "PageInspection", "inspect_page", "find_chromium", "REPR_PATTERNS"]

#: what a Python value printed as itself looks like in a table cell (a reader sees code, not a number)
REPR_PATTERNS = {"a dict": r"\bdict\b|\{'|\{\"", "a numpy array": r"\barray\(", "None": r"\bNone\b",
                 "nan": r"(?<![\w.])nan(?![\w])", "a bool": r"\b(True|False)\b",
                 "an object repr": r"object at 0x|<[\w.]+ object"}

#: the window a reader's laptop shows [CSS px]
WINDOW = (1280, 900)
#: a section's screenshot is cut at this height [CSS px]: its first four screens (the longest run past 10,000)
MAX_SHOT_PX = 4000


class BrowserMissing(RuntimeError):
    """No Chromium on this machine."""


def find_chromium() -> str:
    """The path of Debian's ``chromium`` (or ``$PENDULAB_CHROMIUM``); :class:`BrowserMissing` if none."""
    for name in (os.environ.get("PENDULAB_CHROMIUM"), "chromium", "chromium-browser"):
        path = name and shutil.which(name)
        if path:
            return path
    raise BrowserMissing("chromium is not installed: `make install` (or `make test`) installs Debian's chromium "
                         "package (sudo apt-get install -y chromium), as it does ngspice")


@dataclass(frozen=True)
class PageInspection:
    """What the browser saw on one page (see the module docstring)."""

    url: str
    console: tuple            # (level, text) of every console message, script error and failed load
    broken_images: tuple      # src of each <img> that did not decode
    broken_links: tuple       # href of each link to a missing file or a missing #anchor
    sections: tuple           # (id, title, in_contents) of each <h2>
    tables: dict              # table id (or "table-N") -> rows of cell texts
    screenshots: dict = field(default_factory=dict)   # section id -> PNG path

    def repr_cells(self) -> list[str]:
        """The table cells that show a Python repr: ``"table row,col 'text' (what)"``."""
        found = []
        for tid, rows in self.tables.items():
            for i, row in enumerate(rows):
                for j, text in enumerate(row):
                    for what, pat in REPR_PATTERNS.items():
                        if re.search(pat, text):
                            found.append(f"{tid} row {i} col {j}: {text[:80]!r} ({what})")
        return found

    def problems(self) -> list[str]:
        """Everything a reader would trip over, one line each (empty: the page is sound)."""
        out = [f"console {lvl}: {text}" for lvl, text in self.console if lvl in ("error", "warning")]
        out += [f"image does not load: {s}" for s in self.broken_images]
        out += [f"link leads nowhere: {h}" for h in self.broken_links]
        out += [f"section not in the contents: {t!r} (id {i!r})" for i, t, inc in self.sections if not inc]
        out += [f"Python repr in a table: {c}" for c in self.repr_cells()]
        return out


class _Pipe:
    """The DevTools protocol over chromium's pipe: ``call(method, params, session)`` -> result."""

    def __init__(self, proc, to_browser: int, from_browser: int):
        self.proc, self.wfd, self.rfd = proc, to_browser, from_browser
        self.buf, self.events, self.next_id = b"", [], 0

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("chromium did not answer within the time allowed")
            ready, _, _ = select.select([self.rfd], [], [], left)
            if ready:
                chunk = os.read(self.rfd, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed its pipe (exit status {self.proc.poll()})")
                self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, params: dict | None = None, session: str | None = None, timeout_s: float = 60.0):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.wfd, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            m = self._message(deadline)
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"chromium: {method}: {m['error'].get('message')}")
                return m.get("result", {})
            self.events.append(m)

    def wait_event(self, method: str, timeout_s: float = 60.0) -> dict:
        for i, m in enumerate(self.events):
            if m.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout_s
        while True:
            m = self._message(deadline)
            if m.get("method") == method:
                return m
            self.events.append(m)


def _launch(binary: str, profile: str):
    """chromium headless with its DevTools pipe on its fds 3 (commands in) and 4 (answers out)."""
    cmd_r, cmd_w = os.pipe()
    ans_r, ans_w = os.pipe()
    # copies above 9, closed at exec, so that putting them at 3 and 4 in the child clobbers neither
    high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (cmd_r, ans_w)]

    def fds():  # in the child, after the fork: its fds 3 and 4 (dup2 leaves them open across exec)
        os.dup2(high[0], 3)
        os.dup2(high[1], 4)

    args = [binary, "--headless", "--remote-debugging-pipe", "--no-sandbox", "--disable-gpu",
            "--disable-dev-shm-usage", "--no-first-run", "--no-default-browser-check", "--hide-scrollbars",
            "--allow-file-access-from-files", f"--user-data-dir={profile}", "about:blank"]
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=fds, close_fds=False)   # (close_fds would close 3 and 4 after fds())
    for fd in (cmd_r, ans_w, *high):
        os.close(fd)
    return proc, _Pipe(proc, cmd_w, ans_r)


#: run in the page once everything has loaded: images, links, sections, table cells, section boxes
_SURVEY = r"""
(() => {
  const ids = new Set([...document.querySelectorAll('[id]')].map(e => e.id));
  const navLinks = new Set([...document.querySelectorAll('nav a[href^="#"]')].map(a => a.getAttribute('href').slice(1)));
  const imgs = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  const links = [...document.querySelectorAll('a[href]')].map(a => [a.getAttribute('href'), a.href]);
  const h2 = [...document.querySelectorAll('h2')];
  const sections = h2.map(h => [h.id || '', h.textContent.trim(), !!h.id && navLinks.has(h.id)]);
  const top = e => e.getBoundingClientRect().top + window.scrollY;
  const end = document.documentElement.scrollHeight;
  const boxes = h2.map((h, i) => [h.id || ('section-' + i), top(h), i + 1 < h2.length ? top(h2[i + 1]) : end]);
  const tables = {};
  [...document.querySelectorAll('table')].forEach((t, i) => {
    tables[t.id || ('table-' + i)] = [...t.rows].map(r => [...r.cells].map(c => c.textContent.trim()));
  });
  return {ids: [...ids], imgs, links, sections, boxes, tables, width: document.documentElement.scrollWidth};
})()
"""


def _broken_links(links, ids, page: Path) -> list[str]:
    out = []
    for raw, resolved in links:
        u = urlparse(resolved)
        if raw.startswith("#"):
            if raw[1:] not in ids:
                out.append(raw)
        elif u.scheme == "file":
            target = Path(unquote(u.path))
            if not target.exists():
                out.append(raw)
            elif u.fragment and target == page and u.fragment not in ids:
                out.append(raw)
        elif u.scheme not in ("http", "https", "mailto"):
            out.append(raw)
    return out


def _console(events) -> list[tuple]:
    """(level, text) from the protocol's events: console calls, script errors, the log (failed loads)."""
    out = []
    for m in events:
        p = m.get("params", {})
        if m.get("method") == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            out.append(({"warn": "warning"}.get(p.get("type"), p.get("type", "log")), text))
        elif m.get("method") == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append(("error", d.get("exception", {}).get("description") or d.get("text", "script error")))
        elif m.get("method") == "Log.entryAdded":
            e = p.get("entry", {})
            out.append((e.get("level", "info"), f"{e.get('text', '')} {e.get('url', '')}".strip()))
        elif m.get("method") == "Network.loadingFailed":
            out.append(("error", f"load failed: {p.get('errorText', '')} ({p.get('type', '')})"))
    return out


def inspect_page(index, shots_dir=None, timeout_s: float = 120.0) -> PageInspection:
    """Open ``index`` (an HTML file) in headless Chromium and inspect it (see the module docstring).

    Parameters
    ----------
    index : path
        The page (``index.html`` of a report).
    shots_dir : path, optional
        Where to write ``<section id>.png``, one screenshot per ``<h2>`` section (cut at
        :data:`MAX_SHOT_PX`); none if omitted.
    timeout_s : float
        The longest the browser may take over any one step [s].
    """
    page = Path(index).resolve()
    if not page.is_file():
        raise FileNotFoundError(f"no page at {page}")
    binary = find_chromium()
    with tempfile.TemporaryDirectory(prefix="pendulab-chromium-") as profile:
        proc, cdp = _launch(binary, profile)
        try:
            return _inspect(cdp, page, shots_dir, timeout_s)
        finally:
            try:
                cdp.call("Browser.close", timeout_s=10.0)
            except (RuntimeError, TimeoutError, OSError):
                pass
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            os.close(cdp.wfd)
            os.close(cdp.rfd)


def _inspect(cdp: _Pipe, page: Path, shots_dir, timeout_s: float) -> PageInspection:
    target = cdp.call("Target.createTarget", {"url": "about:blank"}, timeout_s=timeout_s)["targetId"]
    sid = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log", "Network"):
        cdp.call(f"{domain}.enable", session=sid)
    w, h = WINDOW
    cdp.call("Emulation.setDeviceMetricsOverride", {"width": w, "height": h, "deviceScaleFactor": 1,
                                                     "mobile": False}, session=sid)
    cdp.call("Page.navigate", {"url": page.as_uri()}, session=sid, timeout_s=timeout_s)
    cdp.wait_event("Page.loadEventFired", timeout_s=timeout_s)
    survey = cdp.call("Runtime.evaluate", {"expression": _SURVEY, "returnByValue": True}, session=sid,
                      timeout_s=timeout_s)["result"]["value"]
    shots = {}
    if shots_dir is not None:
        shots_dir = Path(shots_dir)
        shots_dir.mkdir(parents=True, exist_ok=True)
        width = max(w, survey["width"])
        for sec, y0, y1 in survey["boxes"]:
            clip = {"x": 0, "y": y0, "width": width, "height": max(1, min(y1 - y0, MAX_SHOT_PX)), "scale": 1}
            png = cdp.call("Page.captureScreenshot", {"format": "png", "clip": clip, "captureBeyondViewport": True},
                           session=sid, timeout_s=timeout_s)["data"]
            path = shots_dir / f"{sec}.png"
            path.write_bytes(base64.b64decode(png))
            shots[sec] = path
    ids = set(survey["ids"])
    return PageInspection(url=page.as_uri(), console=tuple(_console(cdp.events)),
                          broken_images=tuple(survey["imgs"]),
                          broken_links=tuple(_broken_links(survey["links"], ids, page)),
                          sections=tuple(tuple(s) for s in survey["sections"]), tables=survey["tables"],
                          screenshots=shots)
