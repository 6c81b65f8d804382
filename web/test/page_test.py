"""The web companion page in a real headless Chromium against panolocd with the fake robot.

Starts panolocd (world "tiny", the fast test configuration with Monte Carlo localization) with
--web-port 0 and Chromium with its DevTools protocol, loads the page, presses Calibrate, Learn
here (twice) and Go to, and checks the progress and the result the page shows, the particles
on the map and a spot's model picture. Keeps a screenshot of the page at the
end (OUT/web_page.png). Only the standard library: the DevTools protocol is spoken over a
small WebSocket client below.

    python3 page_test.py --daemon PATH/panolocd --chromium /usr/bin/chromium --out DIR
"""

import argparse
import base64
import http.client
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

FAST_CONFIG = """
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "mcl" memorize_frames: 30 }
go_to { timeout_s: 60 progress_window_s: 20 }
"""


class WebSocket:
    """A minimal RFC 6455 client: text frames, masking, fragmentation, ping."""

    def __init__(self, url, timeout=30):
        m = re.match(r"ws://([^/:]+):(\d+)(/.*)", url)
        host, port, path = m.group(1), int(m.group(2)), m.group(3)
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("WebSocket handshake: connection closed")
            head += chunk
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status:
            raise ConnectionError(f"WebSocket handshake refused: {status!r}")
        self.buf = head.split(b"\r\n\r\n", 1)[1]

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("WebSocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def send(self, text, opcode=1):
        data = text.encode() if isinstance(text, str) else text
        header = bytes([0x80 | opcode])
        n = len(data)
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 65536:
            header += bytes([0x80 | 126]) + n.to_bytes(2, "big")
        else:
            header += bytes([0x80 | 127]) + n.to_bytes(8, "big")
        mask = os.urandom(4)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self):
        message = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(self._read(2), "big")
            elif n == 127:
                n = int.from_bytes(self._read(8), "big")
            mask = self._read(4) if b1 & 0x80 else None
            payload = self._read(n)
            if mask:
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
            opcode = b0 & 0x0F
            if opcode == 9:  # ping
                self.send(payload, opcode=10)
                continue
            if opcode == 8:
                raise ConnectionError("WebSocket closed by the peer")
            message += payload
            if b0 & 0x80:
                return message.decode()


class DevTools:
    """Chromium's DevTools protocol on one page target."""

    def __init__(self, browser_ws_url):
        self.ws = WebSocket(browser_ws_url)
        self.next_id = 1
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        self.call("Page.enable", session=True)
        self.call("Runtime.enable", session=True)
        self.console = []

    def call(self, method, session=False, **params):
        rid = self.next_id
        self.next_id += 1
        msg = {"id": rid, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("method") == "Runtime.consoleAPICalled":
                args = reply["params"].get("args", [])
                self.console.append(" ".join(str(a.get("value", a.get("description"))) for a in args))
            if reply.get("method") == "Runtime.exceptionThrown":
                self.console.append(json.dumps(reply["params"]["exceptionDetails"])[:500])
            if reply.get("id") == rid:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def eval(self, expression):
        r = self.call("Runtime.evaluate", session=True, expression=expression,
                      returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"page: {expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression, timeout, what):
        """Polls `expression` in the page until it is truthy (the page's own state)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.eval(expression)
            if value:
                return value
            time.sleep(0.1)
        shown = self.eval('$("result").textContent + " | " + $("message").textContent')
        raise AssertionError(f"timed out after {timeout} s waiting for {what}; page log: "
                             f"{self.console[-5:]}; page shows: {shown!r}")

    def screenshot(self, path):
        data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))


def api(web_url, body):
    """One request through the gateway's HTTP mapping (POST /api/request)."""
    req = urllib.request.Request(web_url + "api/request", data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        reply = json.loads(r.read())["reply"]
    assert reply["status"]["code"] == "OK", reply
    return reply


def press_and_wait_goal(dev, button, timeout=120):
    """Presses a goal button; waits for the page to show the goal's result; returns it."""
    dev.eval(f'$("result").textContent = ""; delete $("result").dataset.state; '
             f'$("{button}").click(); true')
    dev.wait_for('$("result").dataset.state', timeout, f"the result of '{button}'")
    return dev.eval('({state: $("result").dataset.state, text: $("result").textContent, '
                    'progress: Number($("progress").dataset.events || 0), '
                    'fraction: $("progress").value})')


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--daemon", required=True)
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--out", required=True, help="where the screenshot goes")
    args = parser.parse_args()
    if not shutil.which(args.chromium):
        print(f"page_test: {args.chromium} not found (scripts/bootstrap.sh installs chromium)")
        return 1
    os.makedirs(args.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="panoloc-web-test-")
    procs = []
    try:
        config = os.path.join(work, "fast.conf")
        with open(config, "w") as f:
            f.write(FAST_CONFIG)
        log = open(os.path.join(work, "panolocd.log"), "w")
        daemon = subprocess.Popen(
            [args.daemon, "--data-dir", os.path.join(work, "data"), "--listen", "127.0.0.1:0",
             "--robot", "sim:tiny", "--config", config, "--web-port", "0"],
            stdout=subprocess.PIPE, stderr=log, text=True)
        procs.append(daemon)
        first = daemon.stdout.readline()
        web_line = daemon.stdout.readline()
        assert first.startswith("listening on "), first
        assert web_line.startswith("web page on "), web_line
        web_url = web_line.split()[-1]
        print(f"page_test: daemon {first.split()[-1]}, page {web_url}")

        # The gateway's own checks: info, a bad request, an unknown file.
        with urllib.request.urlopen(web_url + "api/info", timeout=10) as r:
            info = json.loads(r.read())
        assert info["api_major"] == 1 and len(info["daemon_instance_id"]) == 16, info
        try:
            urllib.request.urlopen(urllib.request.Request(
                web_url + "api/request", data=b'{"no_such_request": {}}'), timeout=10)
            raise AssertionError("a bad request was accepted")
        except urllib.error.HTTPError as e:
            assert e.code == 400, e.code
            assert "no_such_request" in json.loads(e.read())["reply"]["status"]["message"]

        # Without the token: no page of another origin, no name other than loopback's.
        port = int(web_url.rstrip("/").rsplit(":", 1)[1])
        for headers in ({"Origin": "http://evil.example"}, {"Host": f"evil.example:{port}"}):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("POST", "/api/request", body='{"get_status": {}}',
                         headers=dict({"Content-Type": "application/json"}, **headers))
            r = conn.getresponse()
            assert r.status == 401, (headers, r.status)
            assert json.loads(r.read())["error"], headers
            conn.close()

        profile = os.path.join(work, "chromium")
        chromium = subprocess.Popen(
            [args.chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--disable-dev-shm-usage", "--no-first-run", "--remote-debugging-port=0",
             f"--user-data-dir={profile}", "--window-size=1280,1150", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        procs.append(chromium)
        browser_url = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = chromium.stderr.readline()
            if not line:
                break
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                browser_url = m.group(1)
                break
        assert browser_url, "Chromium did not start its DevTools endpoint"
        dev = DevTools(browser_url)
        dev.call("Emulation.setDeviceMetricsOverride", session=True, width=1280, height=1150,
                 deviceScaleFactor=1, mobile=False)
        dev.call("Page.navigate", session=True, url=web_url)
        dev.wait_for('typeof $ === "function" && document.getElementById("connection") && '
                     '$("connection").textContent === "connected" && '
                     '$("state").textContent.startsWith("state: idle")', 30,
                     "the page to connect and show the state")

        r = press_and_wait_goal(dev, "calibrate")
        assert r["state"] == "SUCCEEDED", r
        print(f"page_test: calibrate: {r['text']} ({r['progress']} progress events shown)")
        assert r["progress"] > 0, r

        # Learn here at the start (the first spot is the map origin), then carried 0.3 m east.
        dev.eval('$("learn-name").value = "west"; true')
        r = press_and_wait_goal(dev, "learn")
        assert r["state"] == "SUCCEEDED", r
        assert r["progress"] > 0 and r["fraction"] == 1, r
        pose = api(web_url, {"sim_true_pose": {}})["sim_pose"]
        api(web_url, {"sim_teleport": {"x_m": pose["x_m"] + 0.3, "y_m": pose["y_m"],
                                       "heading_deg": pose["heading_deg"]}})
        dev.eval('$("learn-name").value = "east"; $("learn-x").value = "0.3"; '
                 '$("learn-y").value = "0"; true')
        r = press_and_wait_goal(dev, "learn")
        assert r["state"] == "SUCCEEDED", r
        dev.wait_for('$("spots").children.length === 2', 10, "both spots in the list")
        learned = dev.eval('$("spots").innerText')
        print(f"page_test: learned: {learned!r}")

        # Monte Carlo localization's particles on the map (the PARTICLES events).
        n = dev.wait_for('Number($("map").dataset.particles || 0)', 30, "particles on the map")
        assert 0 < n <= 200, n
        assert "particles shown" in dev.eval('$("particles").textContent')
        print(f"page_test: {n} particles on the map")

        # A spot's panorama model as a picture: on the page, and straight from the gateway.
        dev.wait_for('$("spot-model").dataset.spot === "east" || '
                     '$("spot-model").dataset.spot === "west"', 20, "a spot model picture")
        dev.eval('$("model-spot").value = "west"; $("model-spot").onchange(); true')
        dev.wait_for('$("spot-model").dataset.spot === "west" && $("spot-model").complete', 20,
                     "the picture of 'west'")
        size = dev.eval('[$("spot-model").naturalWidth, $("spot-model").naturalHeight]')
        assert size == [320, 208], size
        assert "'west'" in dev.eval('$("model-caption").textContent')
        with urllib.request.urlopen(web_url + "api/spot.png?name=west", timeout=10) as r:
            assert r.headers["Content-Type"] == "image/png", r.headers
            assert r.read(8) == b"\x89PNG\r\n\x1a\n"
        try:
            urllib.request.urlopen(web_url + "api/spot.png?name=no%20such%20spot", timeout=10)
            raise AssertionError("the picture of an unknown spot was served")
        except urllib.error.HTTPError as e:
            assert e.code == 404, e.code
            assert "no such spot" in json.loads(e.read())["error"]
        print(f"page_test: spot model picture {size[0]}x{size[1]}")

        # Go to the first spot from a little away.
        api(web_url, {"sim_teleport": {"x_m": pose["x_m"] + 0.2, "y_m": pose["y_m"] + 0.1,
                                       "heading_deg": pose["heading_deg"] + 15}})
        dev.wait_for('[...$("goto-name").options].some(o => o.value === "west")', 10,
                     "spot 'west' in the go-to list")
        dev.eval('$("goto-name").value = "west"; true')
        r = press_and_wait_goal(dev, "goto")
        print(f"page_test: go to: {r['text']} ({r['progress']} progress events shown)")
        assert r["state"] in ("SUCCEEDED", "ABORTED"), r
        assert "go_to 'west'" in r["text"], r
        assert r["progress"] > 0, r
        # The map and the plot got data.
        pose_text = dev.eval('$("pose").textContent')
        assert pose_text.startswith("x "), pose_text
        assert dev.eval('$("plot-legend").textContent.includes("west")')

        shot = os.path.join(args.out, "web_page.png")
        dev.screenshot(shot)
        print(f"page_test: screenshot {shot}")
        print("page_test: 1 passed, 0 failed")
        return 0
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
