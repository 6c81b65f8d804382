#!/usr/bin/python3
"""The reference bridge against the real panolocd, on the synthetic room (no camera in CI),
streaming JPEG: the daemon accepts its hello and frames, `panoloc status` shows it, calibrate
and a learn run on its frames (the learn's turn reaching the motor driver), and the daemon
reports bearings to the learned spot; the bridge stopped and started again, a fault names the
lost link and `panoloc clear-fault` returns the daemon to work.

Usage: bridge_test.py PANOLOCD PANOLOC PROTO_PY_DIR
Waits are on output lines and CLI replies with timeouts, never sleeps.
"""

import os
import re
import selectors
import shutil
import subprocess
import sys
import tempfile
import time

FAST_CONFIG = """
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
"""


def wait_for_line(proc, stream, pattern, timeout_s, seen):
    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not sel.select(deadline - time.monotonic()):
            break
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        m = re.search(pattern, line)
        if m:
            return m
    raise AssertionError("no line matching %r within %s s; got:\n%s" % (pattern, timeout_s, "".join(seen)))


def check_serial_pan_driver():
    """The pan-servo driver on a pseudo-terminal: turning becomes "pan <degrees>" lines."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import webcam_bridge
    master, slave = os.openpty()
    driver = webcam_bridge.SerialPanDriver(lambda text: None, os.ttyname(slave), 115200)
    driver.set_body(0.0, 1.0)  # 1 rad/s
    driver.step(0.5)
    line = os.read(master, 100).decode()
    assert line == "pan 28.6\n", repr(line)
    _, (x, y, heading) = driver.state()
    assert (x, y) == (0.0, 0.0) and abs(heading - 0.5) < 1e-12, (x, y, heading)


def main():
    panolocd, panoloc, proto_dir = sys.argv[1:4]
    check_serial_pan_driver()
    bridge = os.path.join(os.path.dirname(os.path.abspath(__file__)), "webcam_bridge.py")
    tmp = tempfile.mkdtemp(prefix="panoloc-bridge-test-")
    config = os.path.join(tmp, "fast.conf")
    with open(config, "w") as f:
        f.write(FAST_CONFIG)
    daemon = bot = None
    log = open(os.path.join(tmp, "panolocd.log"), "w")
    try:
        daemon = subprocess.Popen([panolocd, "--data-dir", tmp, "--listen", "127.0.0.1:0", "--robot",
                                   "link:127.0.0.1:0,timeout_s=20", "--config", config],
                                  stdout=subprocess.PIPE, stderr=log, text=True)
        api = wait_for_line(daemon, daemon.stdout, r"listening on (\S+)", 30, []).group(1)
        cli = [panoloc, "--connect", api, "--timeout", "120"]

        def run(*args):
            r = subprocess.run(cli + list(args), capture_output=True, text=True, timeout=300)
            return r.returncode, r.stdout + r.stderr

        rc, out = run("status")
        assert rc == 0, out
        link = re.search(r"robot:\s+link:(\S+) \(waiting for a robot\)", out)
        assert link, out
        bot_args = ["/usr/bin/python3", bridge, "--connect", link.group(1), "--synthetic", "--format", "jpeg",
                    "--name", "turntable", "--proto-dir", proto_dir, "--once"]
        bot = subprocess.Popen(bot_args, stderr=subprocess.PIPE, text=True)
        bot_lines = []
        wait_for_line(bot, bot.stderr, r"connected to panolocd", 30, bot_lines)
        rc, out = run("status")
        assert rc == 0 and "(robot 'turntable' from 127.0.0.1:" in out, out

        rc, out = run("calibrate")
        assert rc == 0, "calibrate failed:\n" + out
        rc, out = run("learn-spot", "a")
        assert rc == 0, "learn-spot failed:\n" + out
        # Bearings to the spot just learned, from the bridge's frames.
        rc, out = run("watch", "--topics", "bearing", "--count", "5")
        assert rc == 0 and re.search(r"bearing: a -?\d+\.\d deg", out), out
        rc, out = run("status")
        frames = int(re.search(r"frames:\s+(\d+)", out).group(1))
        assert frames > 100, out
        # The body commands of the learn's turn reached the motor driver.
        bot.terminate()
        rest = bot.stderr.read()
        bot_lines.append(rest)
        assert re.search(r"body 0\.000 m/s -?[1-9]", "".join(bot_lines)), "".join(bot_lines)
        bot.wait(10)
        # The bridge gone: a fault naming the lost link. Back: `panoloc clear-fault` recovers.
        bot = subprocess.Popen(bot_args, stderr=subprocess.PIPE, text=True)
        wait_for_line(bot, bot.stderr, r"connected to panolocd", 30, bot_lines)
        rc, out = run("status")
        assert rc == 0 and re.search(r"state:\s+fault \(robot failed: robot link lost: robot 'turntable'", out), out
        rc, out = run("clear-fault")
        assert rc == 0 and "fault cleared" in out, out
        rc, out = run("watch", "--topics", "bearing", "--count", "3")
        assert rc == 0 and re.search(r"bearing: a -?\d+\.\d deg", out), out
        rc, out = run("status")
        assert rc == 0 and "state:       fault" not in out, out
        check_tls_link(panolocd, panoloc, proto_dir, bridge, tmp)
        print("bridge_test: ok (%d frames; TLS link with the pinned certificate)" % frames)
        return 0
    finally:
        for p in (bot, daemon):
            if p and p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


def check_tls_link(panolocd, panoloc, proto_dir, bridge, tmp):
    """A link beyond loopback (0.0.0.0, reached through 127.0.0.1) speaks TLS: a wrong pin is
    refused naming both fingerprints, the right one connects."""
    data = os.path.join(tmp, "tls")
    out = subprocess.run([panolocd, "token", "--data-dir", data], check=True, capture_output=True,
                         text=True).stdout.split()
    token, fingerprint = out[1], out[3]
    log = open(os.path.join(tmp, "panolocd-tls.log"), "w")
    daemon = bot = None
    try:
        daemon = subprocess.Popen([panolocd, "--data-dir", data, "--listen", "127.0.0.1:0", "--robot",
                                   "link:0.0.0.0:0,timeout_s=20"],
                                  stdout=subprocess.PIPE, stderr=log, text=True)
        api = wait_for_line(daemon, daemon.stdout, r"listening on (\S+)", 30, []).group(1)
        status = subprocess.run([panoloc, "--connect", api, "status"], capture_output=True, text=True,
                                timeout=60).stdout
        port = re.search(r"link:0\.0\.0\.0:(\d+) \(waiting for a robot\)", status).group(1)
        args = ["/usr/bin/python3", bridge, "--connect", "127.0.0.1:" + port, "--synthetic",
                "--proto-dir", proto_dir, "--once", "--token", token]
        wrong = subprocess.run(args + ["--fingerprint", "e" * 64], capture_output=True, text=True,
                               timeout=60)
        assert wrong.returncode == 2, wrong.stderr
        assert "has SHA-256 fingerprint %s, expected %s" % (fingerprint, "e" * 64) in wrong.stderr, \
            wrong.stderr
        bot = subprocess.Popen(args + ["--fingerprint", fingerprint], stderr=subprocess.PIPE,
                               text=True)
        wait_for_line(bot, bot.stderr, r"connected to panolocd", 30, [])
    finally:
        for p in (bot, daemon):
            if p and p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        log.close()


if __name__ == "__main__":
    sys.exit(main())
