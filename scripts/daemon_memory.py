#!/usr/bin/env python3
"""The daemon's resident memory (RSS) with 1, 4 and 20 learned spots, and its peak while learning.

Starts the real panolocd on loopback (fake robot, lockstep, a temporary data directory),
calibrates, then learns spots on a 5 x 4 grid 0.4 m apart around the start, carrying the fake
robot to each one. After each learn it lets 3 s of robot time pass (the spot model job and its
install) and reads VmRSS from /proc; during each learn a thread reads VmRSS every 5 ms, whose
largest value is the peak while learning. Prints one line per spot and a summary table.

    scripts/daemon_memory.py [--bin build/bin] [--world living_room] [--spots 20] [--json FILE]
"""

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time

FAST_CONFIG = "learning { body_turn_rate_deg_s: 60 }\n"


def status_kib(pid, key):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise RuntimeError("no %s in /proc/%d/status" % (key, pid))


class PeakSampler:
    """Reads VmRSS every 5 ms until stopped; keeps the largest value."""

    def __init__(self, pid):
        self.pid = pid
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.005):
            try:
                self.peak = max(self.peak, status_kib(self.pid, "VmRSS"))
            except (OSError, RuntimeError):
                return

    def stop(self):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, status_kib(self.pid, "VmRSS"))
        return self.peak


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bin", default="build/bin", help="where panolocd and panoloc are")
    parser.add_argument("--world", default="living_room", help="the fake robot's world")
    parser.add_argument("--spots", type=int, default=20, help="spots to learn (1-20)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    if not 1 <= args.spots <= 20:
        parser.error("--spots must be in [1, 20], got %d" % args.spots)
    for exe in ("panolocd", "panoloc"):
        if not os.access(os.path.join(args.bin, exe), os.X_OK):
            parser.error("%s not found in %s (build it, or give --bin)" % (exe, args.bin))

    top = tempfile.mkdtemp(prefix="panoloc-memory-")
    data = os.path.join(top, "data")
    os.mkdir(data, 0o700)
    config = os.path.join(top, "fast.conf")
    with open(config, "w") as f:
        f.write(FAST_CONFIG)
    port = free_port()
    log = open(os.path.join(top, "panolocd.log"), "w+")
    proc = subprocess.Popen(
        [os.path.join(args.bin, "panolocd"), "--data-dir", data, "--listen",
         "127.0.0.1:%d" % port, "--robot", "sim:" + args.world, "--config", config,
         "--lockstep"], stdout=log, stderr=subprocess.STDOUT)
    env = dict(os.environ, PANOLOC_CONNECT="127.0.0.1:%d" % port, PANOLOC_DATA_DIR=data)

    def cli(*cmd, out=False):
        r = subprocess.run([os.path.join(args.bin, "panoloc")] + list(cmd), env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            raise RuntimeError("panoloc %s: exit %d: %s" % (" ".join(cmd), r.returncode,
                                                            r.stderr.strip()))
        return r.stdout if out else None

    figures = {"world": args.world, "spots": []}
    try:
        deadline = time.monotonic() + 60
        while True:  # until it answers (it binds after opening the store)
            try:
                cli("status")
                break
            except RuntimeError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("panolocd did not start; see its log " + log.name)
                time.sleep(0.1)
        figures["started_kib"] = status_kib(proc.pid, "VmRSS")
        print("panolocd pid %d: RSS %.1f MB after the start" %
              (proc.pid, figures["started_kib"] / 1024), flush=True)
        cli("calibrate")
        cli("sim", "advance", "3")
        figures["calibrated_kib"] = status_kib(proc.pid, "VmRSS")
        start = json.loads(cli("sim", "pose", "--json", out=True))
        sx, sy = start.get("x_m", 0.0), start.get("y_m", 0.0)
        heading = start.get("heading_deg", 0.0)
        grid = [(-0.8 + 0.4 * i, -0.6 + 0.4 * j) for j in range(4) for i in range(5)]
        for k in range(1, args.spots + 1):
            dx, dy = grid[k - 1]
            cli("sim", "teleport", "%.3f" % (sx + dx), "%.3f" % (sy + dy), "%.1f" % heading)
            sampler = PeakSampler(proc.pid)
            t0 = time.monotonic()
            cli("learn-spot", "s%02d" % k, "--at", "%.3f" % dx, "%.3f" % dy)
            cli("sim", "advance", "3")
            peak = sampler.stop()
            rss = status_kib(proc.pid, "VmRSS")
            figures["spots"].append({"spots": k, "rss_kib": rss, "peak_learning_kib": peak})
            print("spot %2d of %d: RSS %.1f MB, peak while learning %.1f MB (%.0f s)" %
                  (k, args.spots, rss / 1024, peak / 1024, time.monotonic() - t0), flush=True)
        figures["hwm_kib"] = status_kib(proc.pid, "VmHWM")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        if proc.returncode not in (0, -15, None):
            print("panolocd exited %s; its log:" % proc.returncode, file=sys.stderr)
            with open(log.name) as f:
                sys.stderr.write(f.read()[-4000:])
        shutil.rmtree(top, ignore_errors=True)

    by_count = {s["spots"]: s for s in figures["spots"]}
    print("\n| spots | RSS | peak while learning that spot |")
    print("|---|---|---|")
    print("| 0 (calibrated) | %.1f MB | |" % (figures["calibrated_kib"] / 1024))
    for n in (1, 4, 20):
        if n in by_count:
            s = by_count[n]
            print("| %d | %.1f MB | %.1f MB |" % (n, s["rss_kib"] / 1024,
                                                 s["peak_learning_kib"] / 1024))
    print("largest RSS of the run (VmHWM): %.1f MB" % (figures["hwm_kib"] / 1024))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
