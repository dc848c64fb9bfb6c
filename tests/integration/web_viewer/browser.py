#!/usr/bin/env python3
"""Opens a page in headless Chromium and reports what a person would see.

Drives Chromium over the DevTools protocol on a pipe (`--remote-debugging-pipe`: NUL
separated JSON on file descriptors 3 and 4), so only the Python standard library is
needed. Waits until the Rerun web viewer shows its canvas (the page's loading text
gone), takes two screenshots `--interval-s` apart, and prints one JSON object:

  title, canvas {css and backing sizes, visible}, center_text (the page's loading or
  error text, shown or not), webgl (the renderer string WebGL2 reports), console (every
  error the page logged, console and network), screenshots [{distinct colours,
  non-background fraction}], changed_fraction (pixels that differ between the two),
  timing (including each screenshot's wall-clock time, Unix s).

Exit status 0 when the page got that far (the caller judges the numbers), 2 when
Chromium or the page never got there (the reason on stderr).

Usage: browser.py --url URL --out shot.png [--width 1280 --height 800]
                  [--timeout-s 120] [--interval-s 3] [--chromium chromium] [--hold-s 0]
                  [--first-out first.png]
"""

import argparse
import base64
import fcntl
import json
import os
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
import zlib


class Cdp:
    """A DevTools protocol client on Chromium's debugging pipe."""

    def __init__(self, proc, to_browser, from_browser):
        self.proc = proc
        self.w = to_browser
        self.r = from_browser
        self.next_id = 0
        self.buf = b""
        self.events = []

    def _read_msg(self, deadline, method):
        while b"\0" not in self.buf:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from Chromium to {method}")
            left = deadline - time.monotonic()
            if not select.select([self.r], [], [], max(left, 0.0))[0]:
                continue
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                raise EOFError("Chromium closed the debugging pipe")
            self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method, params=None, session=None, timeout_s=90.0):
        self.next_id += 1
        mid = self.next_id
        msg = {"id": mid, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            m = self._read_msg(deadline, method)
            if m.get("id") == mid:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)


def png_pixels(data):
    """Decodes an 8-bit RGB/RGBA non-interlaced PNG (what Chromium writes): (w, h, rows)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and ctype in (2, 6) and interlace == 0, (depth, ctype)
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append([bytes(line[j * bpp : j * bpp + 3]) for j in range(w)])
        prev = line
    return w, h, rows


def stats(rows):
    """Distinct colours, and the fraction of pixels not the most common colour."""
    counts = {}
    for r in rows:
        for p in r:
            counts[p] = counts.get(p, 0) + 1
    total = sum(counts.values())
    return {
        "distinct_colours": len(counts),
        "non_background_fraction": 1.0 - max(counts.values()) / total,
    }


PAGE_STATE = """(() => {
  const c = document.getElementById('the_canvas_id');
  const t = document.getElementById('center_text');
  let webgl = null;
  try {
    const g = document.createElement('canvas').getContext('webgl2');
    if (g) {
      const d = g.getExtension('WEBGL_debug_renderer_info');
      webgl = d ? g.getParameter(d.UNMASKED_RENDERER_WEBGL) : g.getParameter(g.RENDERER);
    }
  } catch (e) { webgl = 'error: ' + e; }
  return JSON.stringify({
    title: document.title,
    canvas: c ? {css_width: c.clientWidth, css_height: c.clientHeight,
                 width: c.width, height: c.height,
                 visible: c.classList.contains('visible')} : null,
    center_text: t ? {visible: t.classList.contains('visible'),
                      text: t.innerText.trim().slice(0, 400)} : null,
    webgl: webgl,
    gpu: !!navigator.gpu,
  });
})()"""


def console_errors(events):
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append({"kind": "exception", "text": d.get("exception", {}).get("description") or d.get("text")})
        elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            out.append({"kind": "console." + p["type"], "text": text[:500]})
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            en = p["entry"]
            out.append({"kind": "log." + en.get("source", ""), "text": en.get("text", "")[:500], "url": en.get("url", "")})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--out", required=True, help="the second screenshot, PNG")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=800)
    ap.add_argument("--timeout-s", type=float, default=120.0)
    ap.add_argument("--interval-s", type=float, default=3.0)
    ap.add_argument("--settle-s", type=float, default=4.0, help="after the canvas shows")
    ap.add_argument("--chromium", default="chromium")
    ap.add_argument("--online", action="store_true",
                    help="let the page reach hosts other than its own")
    ap.add_argument("--first-out", help="also write the first screenshot here")
    ap.add_argument("--hold-s", type=float, default=0.0,
                    help="keep the page open this long after the screenshots (cost runs)")
    a = ap.parse_args()

    profile = tempfile.mkdtemp(prefix="vgyro-chromium-")
    to_b_r, to_b_w = os.pipe()
    from_b_r, from_b_w = os.pipe()

    def child_fds():
        # Out of the way first, so that neither dup2 closes the other's source.
        r = fcntl.fcntl(to_b_r, fcntl.F_DUPFD, 10)
        w = fcntl.fcntl(from_b_w, fcntl.F_DUPFD, 10)
        os.dup2(r, 3)
        os.dup2(w, 4)

    args = [
        a.chromium,
        "--headless=new",
        "--remote-debugging-pipe",
        f"--user-data-dir={profile}",
        f"--window-size={a.width},{a.height}",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        # Root in a container: no user namespaces for the sandbox.
        "--no-sandbox",
        # No GPU here: WebGL2 through SwiftShader (software), which Chromium only enables
        # for WebGL when asked to.
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
    ]
    if not a.online:
        # An offline test bench, the same with or without internet: only the page's own
        # host resolves (Rerun's page also asks Google Fonts, its telemetry and its
        # examples manifest; those fail and are reported under `console`).
        host = urllib.parse.urlsplit(a.url).hostname
        args.append(f"--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE {host}")
    args.append("about:blank")
    t0 = time.monotonic()
    log = open(os.path.join(profile, "chromium.log"), "wb")
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                            preexec_fn=child_fds, pass_fds=(3, 4))
    os.close(to_b_r)
    os.close(from_b_w)
    cdp = Cdp(proc, to_b_w, from_b_r)
    result = {"url": a.url}
    try:
        target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for m in ("Runtime.enable", "Log.enable", "Page.enable"):
            cdp.call(m, session=sess)
        cdp.call("Emulation.setDeviceMetricsOverride",
                 {"width": a.width, "height": a.height, "deviceScaleFactor": 1, "mobile": False},
                 session=sess)
        cdp.call("Page.navigate", {"url": a.url}, session=sess)
        deadline = time.monotonic() + a.timeout_s
        state = None
        while time.monotonic() < deadline:
            r = cdp.call("Runtime.evaluate", {"expression": PAGE_STATE, "returnByValue": True}, session=sess)
            v = r.get("result", {}).get("value")
            state = json.loads(v) if v else None
            if state and state["canvas"] and state["canvas"]["visible"] and not (
                state["center_text"] and state["center_text"]["visible"]
            ):
                break
            time.sleep(0.5)
        else:
            result.update(state or {})
            result["console"] = console_errors(cdp.events)
            print(json.dumps(result, indent=1))
            print(f"the viewer did not show its canvas within {a.timeout_s} s", file=sys.stderr)
            return 2
        result["timing"] = {"canvas_visible_s": round(time.monotonic() - t0, 2)}
        time.sleep(a.settle_s)
        shots = []
        result["timing"]["shots_unix_s"] = []
        for i in range(2):
            if i:
                time.sleep(a.interval_s)
            png = base64.b64decode(cdp.call("Page.captureScreenshot", {"format": "png"}, session=sess)["data"])
            result["timing"]["shots_unix_s"].append(round(time.time(), 3))
            shots.append(png)
        with open(a.out, "wb") as f:
            f.write(shots[1])
        if a.first_out:
            with open(a.first_out, "wb") as f:
                f.write(shots[0])
        r = cdp.call("Runtime.evaluate", {"expression": PAGE_STATE, "returnByValue": True}, session=sess)
        result.update(json.loads(r["result"]["value"]))
        decoded = [png_pixels(s) for s in shots]
        result["screenshots"] = [dict(stats(rows), width=w, height=h) for w, h, rows in decoded]
        (w0, h0, r0), (w1, h1, r1) = decoded
        if (w0, h0) == (w1, h1):
            diff = sum(p != q for ra, rb in zip(r0, r1) for p, q in zip(ra, rb))
            result["changed_fraction"] = diff / (w0 * h0)
        result["console"] = console_errors(cdp.events)
        result["timing"]["total_s"] = round(time.monotonic() - t0, 2)
        print(json.dumps(result, indent=1), flush=True)
        if a.hold_s > 0:
            time.sleep(a.hold_s)
        return 0
    except (TimeoutError, EOFError, RuntimeError) as e:
        print(f"chromium: {e}; its log:\n" + open(os.path.join(profile, "chromium.log"), errors="replace").read()[-3000:],
              file=sys.stderr)
        return 2
    finally:
        try:
            cdp.call("Browser.close", timeout_s=5)
        except Exception:
            pass
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
