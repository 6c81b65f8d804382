"""The Python client against a real panolocd with the fake robot in the world "tiny".

Run by ctest (python_client_test) with PYTHONPATH at the build tree's python/ folder:
    python3 client_test.py --daemon PATH/TO/panolocd
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

import panoloc
from panoloc import api

# The fast configuration of tests/daemon_test.cc: a whole learn takes about a second.
FAST_CONFIG = """
calibration { sweep_frames: 60 body_turn_rate_deg_s: 90 em_max_iterations: 40 }
learning { min_views_per_sector: 3 body_turn_rate_deg_s: 60 self_check_frames: 15 drift_correction: false }
localization { position_method: "multi_spot" memorize_frames: 30 }
go_to { timeout_s: 60 progress_window_s: 20 }
"""

DAEMON = None


class Daemon:
    """panolocd on an ephemeral loopback port with its own data directory."""

    def __init__(self, data_dir, extra=(), listen="127.0.0.1:0"):
        config = os.path.join(data_dir, "fast.conf")
        with open(config, "w") as f:
            f.write(FAST_CONFIG)
        self.log = open(os.path.join(data_dir, "panolocd.log"), "w")
        self.proc = subprocess.Popen(
            [DAEMON, "--data-dir", data_dir, "--listen", listen, "--robot", "sim:tiny",
             "--config", config, *extra],
            stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("listening on "):
            self.stop()
            raise RuntimeError(f"panolocd did not come up: {line!r}")
        self.address = line.split()[-1]

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)
        self.proc.stdout.close()
        self.log.close()


class PythonClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="panoloc-python-test-")
        # The token is required even on loopback: the client must find it in the data dir.
        cls.daemon = Daemon(cls.dir, ["--require-token"])

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()
        shutil.rmtree(cls.dir, ignore_errors=True)

    def connect(self, **kwargs):
        kwargs.setdefault("data_dir", self.dir)
        c = panoloc.connect(self.daemon.address, **kwargs)
        self.addCleanup(c.close)
        return c

    def test_handshake_token_and_instance(self):
        c = self.connect()
        self.assertEqual(c.hello.api_major, panoloc.API_MAJOR)
        self.assertEqual(len(c.instance_id), 16)
        self.assertGreater(c.hello.daemon_start_time_us, 0)
        # A second connection talks to the same daemon run.
        self.assertEqual(self.connect().instance_id, c.instance_id)
        with self.assertRaises(panoloc.PanolocError) as e:
            panoloc.connect(self.daemon.address, token="0" * 64)
        self.assertEqual(e.exception.code, api.Status.UNAUTHENTICATED)
        with self.assertRaises(panoloc.PanolocError) as e:
            panoloc.connect(self.daemon.address, data_dir=os.path.join(self.dir, "nowhere"))
        self.assertEqual(e.exception.code, api.Status.UNAUTHENTICATED)

    def test_learn_memorize_and_go_to(self):
        c = self.connect(timeout=60)
        self.assertEqual(c.status().state, api.ENGINE_STATE_IDLE)
        self.assertEqual(c.spots(), [])
        cal = c.calibrate()
        self.assertEqual(cal.result(timeout=120).state, api.GoalInfo.SUCCEEDED)
        for name, x in (("a", -0.3), ("b", 0.3)):
            c.sim_teleport(1.0 + x, 1.0, 0.0)
            goal = c.learn_spot(name, at=(x, 0.0))
            fractions = [p.fraction for p in goal.progress(timeout=120)]
            self.assertTrue(fractions, "no progress events")
            self.assertTrue(all(0.0 <= f <= 1.0 for f in fractions))
            info = goal.result()
            self.assertEqual(info.state, api.GoalInfo.SUCCEEDED, info.reason)
            self.assertEqual(info.spot.name, name)
            self.assertAlmostEqual(info.spot.x_m, x)
            self.assertTrue(goal.done())
        self.assertEqual([s.name for s in c.spots()], ["a", "b"])
        self.assertEqual(c.status().state, api.ENGINE_STATE_LOCALIZING)

        # Events: a pose and a bearing per localized frame.
        kinds = set()
        for event in c.watch(["bearing", "pose"], timeout=30):
            kinds.add(event.WhichOneof("body"))
            if {"bearing", "pose"} <= kinds:
                break
        self.assertLessEqual({"bearing", "pose"}, kinds)
        c.subscribe(["particles"])  # accepted (none come with "multi_spot")
        with self.assertRaises(ValueError):
            c.subscribe(["particle"])
        c.subscribe([])

        # A target between the spots; kidnap the robot a little and walk back.
        c.sim_teleport(1.0, 1.0, 0.0)
        target = c.memorize("middle")
        self.assertEqual(target.name, "middle")
        self.assertEqual([t.name for t in c.targets()], ["middle"])
        with self.assertRaises(panoloc.PanolocError) as e:
            c.memorize("middle")
        self.assertEqual(e.exception.code, api.Status.ALREADY_EXISTS)
        c.sim_teleport(1.15, 1.1, 20.0)
        before = c.sim_pose().time_s
        self.assertGreaterEqual(c.sim_advance(0.5).time_s - before, 0.5)
        goal = c.goto("middle")
        progress = list(goal.progress(timeout=120))
        self.assertTrue(progress)
        self.assertTrue(all(p.kind == api.GoalInfo.GO_TO for p in progress))
        info = goal.result()
        self.assertIn(info.state, (api.GoalInfo.SUCCEEDED, api.GoalInfo.ABORTED), info.reason)
        self.assertEqual(c.goal_result(goal.id).state, info.state)

        # Cancel: a walk to the other spot, canceled at once.
        goal = c.goto("a")
        goal.cancel()
        self.assertIn(goal.result(timeout=60).state,
                      (api.GoalInfo.CANCELED, api.GoalInfo.SUCCEEDED))
        # A handle for a goal that already finished.
        self.assertTrue(c.goal(goal.id).done())

        # Export and import under another name.
        data = c.export_spot("a")
        self.assertEqual(data[:8], b"PANOSPOT")
        spot = c.import_spot(data, name="a_copy")
        self.assertEqual(spot.name, "a_copy")
        self.assertAlmostEqual(spot.x_m, -0.3)
        c.forget_spot("a_copy")
        with self.assertRaises(panoloc.PanolocError) as e:
            c.import_spot(b"not a spot file")
        self.assertEqual(e.exception.code, api.Status.INVALID_ARGUMENT)

    def test_refusals_raise_with_code_and_message(self):
        c = self.connect()
        with self.assertRaises(panoloc.PanolocError) as e:
            c.forget_spot("no such spot")
        self.assertEqual(e.exception.code, api.Status.NOT_FOUND)
        self.assertEqual(e.exception.code_name, "NOT_FOUND")
        self.assertIn("no such spot", str(e.exception))
        with self.assertRaises(panoloc.PanolocError) as e:
            c.goal_result(987654)
        self.assertEqual(e.exception.code, api.Status.NOT_FOUND)
        with self.assertRaises(ValueError):
            c.subscribe(["weather"])
        c.close()
        with self.assertRaises(panoloc.PanolocError) as e:
            c.status()
        self.assertEqual(e.exception.code, api.Status.UNAVAILABLE)


class PythonClientTlsTest(unittest.TestCase):
    """A daemon listening beyond loopback (0.0.0.0), reached through 127.0.0.1 with the pin."""

    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="panoloc-python-tls-test-")
        cls.daemon = Daemon(cls.dir, listen="0.0.0.0:0")
        cls.port = int(cls.daemon.address.rsplit(":", 1)[1])
        out = subprocess.run([DAEMON, "token", "--data-dir", cls.dir], check=True,
                             capture_output=True, text=True).stdout.split()
        assert out[0] == "token" and out[2] == "fingerprint", out
        cls.token, cls.fingerprint = out[1], out[3]

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()
        shutil.rmtree(cls.dir, ignore_errors=True)

    def connect(self, **kwargs):
        kwargs.setdefault("token", self.token)
        c = panoloc.connect(f"127.0.0.1:{self.port}", **kwargs)
        self.addCleanup(c.close)
        return c

    def test_pinned_session_answers_and_learns(self):
        c = self.connect(fingerprint=self.fingerprint, timeout=60)
        self.assertTrue(c.tls)
        self.assertEqual(c.status().state, api.ENGINE_STATE_IDLE)
        self.assertEqual(c.calibrate().result(timeout=120).state, api.GoalInfo.SUCCEEDED)
        info = c.learn_spot("sofa", at=(0.0, 0.0)).result(timeout=120)
        self.assertEqual(info.state, api.GoalInfo.SUCCEEDED, info.reason)
        self.assertEqual([s.name for s in c.spots()], ["sofa"])
        data = c.export_spot("sofa")  # a reply of many TLS records
        self.assertGreater(len(data), 1000)
        # The forms openssl prints are the same pin.
        colons = ":".join(self.fingerprint[i:i + 2] for i in range(0, 64, 2)).upper()
        self.assertTrue(self.connect(fingerprint="SHA256 Fingerprint=" + colons).tls)
        self.assertEqual(panoloc.local_fingerprint(self.dir), self.fingerprint)

    def test_wrong_pin_is_refused_naming_both(self):
        with self.assertRaises(panoloc.PanolocError) as e:
            self.connect(fingerprint="c" * 64)
        self.assertEqual(e.exception.code, api.Status.UNAUTHENTICATED)
        self.assertIn(f"has SHA-256 fingerprint {self.fingerprint}, expected {'c' * 64}",
                      str(e.exception))
        with self.assertRaises(ValueError):
            self.connect(fingerprint="12:34")

    def test_plain_client_on_loopback_still_works(self):
        c = self.connect()
        self.assertFalse(c.tls)
        self.assertIn(c.status().state, (api.ENGINE_STATE_IDLE, api.ENGINE_STATE_LOCALIZING))


def main():
    global DAEMON
    parser = argparse.ArgumentParser()
    parser.add_argument("--daemon", required=True, help="the panolocd binary")
    args, rest = parser.parse_known_args()
    DAEMON = args.daemon
    unittest.main(argv=[sys.argv[0], "-v", *rest])


if __name__ == "__main__":
    main()
