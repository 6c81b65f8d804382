#!/usr/bin/env python3
"""The legitimate client's status latency while hostile clients attack the real panolocd.

Starts panolocd on loopback (fake robot in the world "tiny", a temporary data directory, a
spot learned for the export attack), runs each attack of docs/security.md's list in turn and,
while the attack holds, connects a legitimate client that handshakes and asks for the status
(five times; the median and the slowest are printed, connect to reply). Prints the daemon's
resident memory after each attack and checks that the daemon is still up at the end.

    scripts/attack_latency.py [--bin build/bin] [--only NAME ...] [--export-sessions N]

Needs only the Python standard library; speaks the wire format (docs/protocol.md) itself.
"""

import argparse
import base64
import json
import os
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

FAST_CONFIG = """
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
"""

# --- The wire format: varint-length frames of Envelope messages (proto/api.proto).


def varint(n):
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def field_bytes(number, payload):
    return varint(number << 3 | 2) + varint(len(payload)) + payload


def field_varint(number, value):
    return varint(number << 3) + varint(value)


def frame(payload):
    return varint(len(payload)) + payload


def request(rid, body_field, body=b""):
    """An Envelope{request{id, <body_field>: body}} frame."""
    req = field_varint(1, rid) + field_bytes(body_field, body)
    return frame(field_bytes(1, req))


def hello(token=b"", client_name=b"attack_latency"):
    body = field_varint(1, 1) + field_varint(2, 6)
    if token:
        body += field_bytes(3, token)
    body += field_bytes(4, client_name)
    return request(1, 10, body)


GET_STATUS = 11
SUBSCRIBE = 12
EXPORT_SPOT = 23


def parse_fields(data):
    """{field number: [value]} of a protobuf message (varints as int, the rest as bytes)."""
    fields, i = {}, 0
    while i < len(data):
        key, i = read_varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = read_varint(data, i)
        elif wire == 2:
            n, i = read_varint(data, i)
            value, i = data[i:i + n], i + n
        elif wire == 1:
            value, i = data[i:i + 8], i + 8
        elif wire == 5:
            value, i = data[i:i + 4], i + 4
        else:
            raise ValueError("wire type %d" % wire)
        fields.setdefault(number, []).append(value)
    return fields


def read_varint(data, i):
    shift = result = 0
    while True:
        b = data[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


class Conn:
    def __init__(self, port, timeout=10.0):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        self.buf = b""

    def send(self, data):
        self.sock.sendall(data)

    def read_frame(self):
        while True:
            try:
                n, i = read_varint(self.buf, 0)
                if len(self.buf) >= i + n:
                    payload, self.buf = self.buf[i:i + n], self.buf[i + n:]
                    return payload
            except IndexError:
                pass
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed by the daemon")
            self.buf += chunk

    def read_reply(self, rid):
        """The Reply with id `rid` (events skipped): (status code, message)."""
        while True:
            env = parse_fields(self.read_frame())
            if 2 not in env:
                continue
            reply = parse_fields(env[2][0])
            if reply.get(1, [0])[0] != rid:
                continue
            status = parse_fields(reply.get(2, [b""])[0])
            return status.get(1, [0])[0], status.get(2, [b""])[0].decode(errors="replace")

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass


def handshaken(port, token=b""):
    c = Conn(port)
    c.send(hello(token))
    code, msg = c.read_reply(1)
    if code != 0:
        c.close()
        raise RuntimeError("Hello refused: %d %s" % (code, msg))
    return c


def legitimate_status(port):
    """Seconds from connect to the status reply, for a client that handshakes first."""
    start = time.monotonic()
    c = handshaken(port)
    c.send(request(2, GET_STATUS))
    code, msg = c.read_reply(2)
    elapsed = time.monotonic() - start
    c.close()
    if code != 0:
        raise RuntimeError("status refused: %d %s" % (code, msg))
    return elapsed


def rss_kib(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


# --- The attacks. Each sets itself up, returns what to close, and may report a detail.


def attack_idle_sessions(port, n=100):
    return [handshaken(port) for _ in range(n)], "%d idle handshaken sessions" % n


def attack_watchers_and_status(port, n=50):
    watchers = []
    for _ in range(n):
        c = handshaken(port)
        topics = b"".join(field_varint(1, t) for t in (1, 2, 3, 4, 5))
        c.send(request(2, SUBSCRIBE, topics))
        watchers.append(c)
    answered = []

    def status_client():
        try:
            legitimate_status(port)
            answered.append(1)
        except (OSError, RuntimeError, ConnectionError):
            pass

    start = time.monotonic()
    threads = [threading.Thread(target=status_client) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return watchers, "%d watchers; %d status clients at once: %d answered in %.0f ms" % (
        n, n, len(answered), 1000 * (time.monotonic() - start))


def attack_announce_1mib(port, n=1000):
    conns = []
    for _ in range(n):
        c = Conn(port)
        c.send(varint(1 << 20) + b"\0" * 100)
        conns.append(c)
    return conns, "%d connections, each announcing a 1 MiB frame before Hello" % n


def attack_bad_utf8(port, n=1000):
    for _ in range(n):
        c = Conn(port)
        c.send(hello(client_name=b"\xff\xfe bad utf-8"))
        try:
            c.read_frame()
        except (OSError, ConnectionError):
            pass
        c.close()
    return [], "%d connections sending a Hello with a string that is not UTF-8" % n


def attack_wrong_tokens(port, n=100):
    for _ in range(n):
        c = Conn(port)
        c.send(hello(token=b"f" * 64))
        try:
            c.read_frame()
        except (OSError, ConnectionError):
            pass
        c.close()
    return [], "%d Hellos with a wrong token" % n


def attack_pipelined_exports(port, sessions=32, requests=2000):
    conns = []
    body = field_bytes(1, b"home")
    batch = b"".join(request(10 + i, EXPORT_SPOT, body) for i in range(requests))
    for _ in range(sessions):
        c = handshaken(port)
        c.sock.setblocking(False)
        try:
            c.sock.send(batch)  # as much as the socket takes; never read
        except BlockingIOError:
            pass
        conns.append(c)
    time.sleep(1.0)  # let the daemon fill its queues (this is the attack, not a wait for a result)
    return conns, "%d sessions pipelining %d ExportSpot each without reading" % (sessions,
                                                                                 requests)


class ReadingPipeliners:
    """Sessions that pipeline requests and read every reply, so that the engine never idles.

    Each session has a writer thread (sends the batch as the daemon reads it) and a reader
    thread (reads and discards); close() stops both."""

    def __init__(self, port, sessions, batch):
        self.stop = threading.Event()
        self.read_bytes = 0
        self.lock = threading.Lock()
        self.conns = [handshaken(port) for _ in range(sessions)]
        self.threads = []
        for c in self.conns:
            c.sock.settimeout(0.5)
            self.threads.append(threading.Thread(target=self._write, args=(c, batch)))
            self.threads.append(threading.Thread(target=self._read, args=(c,)))
        for t in self.threads:
            t.start()

    def _write(self, c, batch):
        view = memoryview(batch)
        while view and not self.stop.is_set():
            try:
                n = c.sock.send(view)
            except socket.timeout:
                continue
            except OSError:
                return
            view = view[n:]

    def _read(self, c):
        while not self.stop.is_set():
            try:
                chunk = c.sock.recv(1 << 20)
            except socket.timeout:
                continue
            except OSError:
                return
            if not chunk:
                return
            with self.lock:
                self.read_bytes += len(chunk)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join()
        for c in self.conns:
            c.close()


def attack_pipelined_exports_reading(port, sessions=32, requests=2000):
    body = field_bytes(1, b"home")
    batch = b"".join(request(10 + i, EXPORT_SPOT, body) for i in range(requests))
    attackers = ReadingPipeliners(port, sessions, batch)
    time.sleep(0.5)  # let the engine get busy with them (the attack, not a wait for a result)
    with attackers.lock:
        before = attackers.read_bytes
    return [attackers], "%d sessions pipelining %d ExportSpot each and reading the replies" % (
        sessions, requests), lambda: "; %.0f MiB of replies read during the measurement" % (
            (attackers.read_bytes - before) / (1 << 20))


def websocket(port):
    """A WebSocket to the web gateway's /ws (docs/web.md), after its HTTP upgrade."""
    c = Conn(port)
    key = base64.b64encode(os.urandom(16)).decode()
    c.send(("GET /ws HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nUpgrade: websocket\r\n"
            "Connection: Upgrade\r\nSec-WebSocket-Key: %s\r\nSec-WebSocket-Version: 13\r\n\r\n" %
            (port, key)).encode())
    while b"\r\n\r\n" not in c.buf:
        chunk = c.sock.recv(4096)
        if not chunk:
            raise ConnectionError("closed by the web gateway")
        c.buf += chunk
    head, c.buf = c.buf.split(b"\r\n\r\n", 1)
    if not head.startswith(b"HTTP/1.1 101"):
        raise RuntimeError("WebSocket refused: %s" % head.split(b"\r\n")[0].decode())
    return c


def ws_text(payload):
    """A masked WebSocket text frame (a client's frames are masked)."""
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + n.to_bytes(2, "big"))
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def attack_web_pipelined_exports(port, web_port, sessions=32, requests=200):
    conns = []
    batch = b"".join(ws_text(json.dumps({"id": 10 + i, "exportSpot": {"name": "home"}}).encode())
                     for i in range(requests))
    for _ in range(sessions):
        c = websocket(web_port)
        c.sock.setblocking(False)
        try:
            c.sock.send(batch)  # as much as the socket takes; never read
        except BlockingIOError:
            pass
        conns.append(c)
    time.sleep(0.2)  # let the gateway read them (this is the attack, not a wait for a result)
    return conns, "%d WebSockets pipelining %d ExportSpot each without reading" % (sessions,
                                                                                   requests)


def attack_idle_connections(port, n=256):
    return [Conn(port) for _ in range(n)], "%d idle connections (no bytes sent)" % n


ATTACKS = [
    ("idle_sessions", attack_idle_sessions, None),
    ("watchers_and_status", attack_watchers_and_status, None),
    ("announce_1mib", attack_announce_1mib, None),
    ("fd_limit", attack_idle_connections, 128),  # on a daemon started with 128 descriptors
    ("bad_utf8", attack_bad_utf8, None),
    ("pipelined_exports", attack_pipelined_exports, None),
    ("pipelined_exports_reading", attack_pipelined_exports_reading, None),
    ("wrong_tokens", attack_wrong_tokens, None),
    ("web_pipelined_exports", attack_web_pipelined_exports, None),
]


def free_port():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


class Daemon:
    def __init__(self, bindir, data_dir, nofile=None):
        self.port, self.web_port = free_port(), free_port()
        config = os.path.join(data_dir, "fast.conf")
        with open(config, "w") as f:
            f.write(FAST_CONFIG)
        cmd = [os.path.join(bindir, "panolocd"), "--data-dir", data_dir, "--listen",
               "127.0.0.1:%d" % self.port, "--web-port", str(self.web_port), "--robot",
               "sim:tiny", "--config", config]
        if nofile:
            cmd = ["prlimit", "--nofile=%d:%d" % (nofile, nofile)] + cmd
        self.log = open(os.path.join(data_dir, "..", "panolocd-%d.log" % self.port), "w+")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while True:  # until it accepts (it binds after loading the store)
            try:
                legitimate_status(self.port)
                return
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("panolocd did not start")
                time.sleep(0.05)

    def protobuf_log_lines(self):
        self.log.flush()
        self.log.seek(0)
        return sum(1 for line in self.log if "protobuf" in line)

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=30)
        self.log.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="build/bin", help="where panolocd and panoloc are")
    parser.add_argument("--only", nargs="*", help="run only these attacks")
    parser.add_argument("--export-sessions", type=int, default=32,
                        help="sessions of the pipelined_exports attacks (default 32)")
    args = parser.parse_args()
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    top = tempfile.mkdtemp(prefix="panoloc-attack-")
    daemons = []
    try:
        main_dir = os.path.join(top, "data")
        os.mkdir(main_dir, 0o700)
        d = Daemon(args.bin, main_dir)
        daemons.append(d)
        env = dict(os.environ, PANOLOC_CONNECT="127.0.0.1:%d" % d.port,
                   PANOLOC_DATA_DIR=main_dir)
        for cmd in (["calibrate"], ["learn-spot", "home"]):
            subprocess.run([os.path.join(args.bin, "panoloc")] + cmd, env=env, check=True,
                           stdout=subprocess.DEVNULL)
        print("panolocd pid %d on port %d, RSS %d KiB; legitimate status %.1f ms" %
              (d.proc.pid, d.port, rss_kib(d.proc.pid), 1000 * legitimate_status(d.port)))
        for name, attack, nofile in ATTACKS:
            if args.only and name not in args.only:
                continue
            target = d
            if nofile:
                fd_dir = os.path.join(top, "data-" + name)
                os.mkdir(fd_dir, 0o700)
                target = Daemon(args.bin, fd_dir, nofile=nofile)
                daemons.append(target)
            if name.startswith("pipelined_exports"):
                result = attack(target.port, sessions=args.export_sessions)
            elif name.startswith("web_"):
                result = attack(target.port, target.web_port)
            else:
                result = attack(target.port)
            conns, what = result[0], result[1]
            times = [legitimate_status(target.port) for _ in range(5)]
            extra = result[2]() if len(result) > 2 else ""
            if name == "bad_utf8":
                extra = ", %d protobuf log lines" % target.protobuf_log_lines()
            print("%-25s %s: status median %.1f ms, slowest %.1f ms; RSS %d KiB%s" %
                  (name, what, 1000 * statistics.median(times), 1000 * max(times),
                   rss_kib(target.proc.pid), extra))
            sys.stdout.flush()
            for c in conns:
                c.close()
            if target is not d:
                target.stop()
                daemons.remove(target)
        if d.proc.poll() is not None:
            print("panolocd exited with status %d" % d.proc.returncode)
            return 1
        print("panolocd still up; legitimate status %.1f ms" % (1000 * legitimate_status(d.port)))
        return 0
    finally:
        for d in daemons:
            d.stop()
        shutil.rmtree(top, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
