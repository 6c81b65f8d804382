"""The panolocd API over TCP: framing, handshake, requests, goals and events."""

import collections
import hashlib
import ipaddress
import os
import socket
import ssl
import threading
import time

from panoloc._proto import api_pb2 as api

API_MAJOR = 1
API_MINOR = 7
DEFAULT_PORT = 7878
# The daemon refuses frames over 1 MiB; the client refuses to read larger ones too.
MAX_FRAME_BYTES = 1 << 20

_TOPICS = {
    "bearing": api.SubscribeRequest.BEARING,
    "pose": api.SubscribeRequest.POSE,
    "state": api.SubscribeRequest.STATE,
    "goals": api.SubscribeRequest.GOALS,
    # Monte Carlo localization's particles (ParticlesEvent), with position method "mcl".
    "particles": api.SubscribeRequest.PARTICLES,
}

_FINAL_STATES = (api.GoalInfo.SUCCEEDED, api.GoalInfo.CANCELED, api.GoalInfo.ABORTED)


class PanolocError(Exception):
    """A request the daemon refused, or a client-side failure.

    ``code`` is the status code (``api.Status.NOT_FOUND`` ...), ``code_name`` its name;
    client-side failures use DEADLINE_EXCEEDED (no reply in time) and UNAVAILABLE (not
    connected, connection lost).
    """

    def __init__(self, code, message, request=""):
        self.code = code
        self.code_name = api.Status.Code.Name(code) if code in api.Status.Code.values() else str(code)
        self.message = message
        self.request = request
        where = request + ": " if request else ""
        super().__init__(f"{where}{self.code_name}: {message}" if message else f"{where}{self.code_name}")


def default_data_dir():
    """$PANOLOC_DATA_DIR, else ~/.local/share/panoloc (as panolocd)."""
    env = os.environ.get("PANOLOC_DATA_DIR")
    if env:
        return env
    return os.path.join(os.path.expanduser("~"), ".local", "share", "panoloc")


def default_token(data_dir=None):
    """$PANOLOC_TOKEN, else the first line of DATA_DIR/token when readable, else ""."""
    env = os.environ.get("PANOLOC_TOKEN")
    if env and data_dir is None:
        return env
    path = os.path.join(data_dir or default_data_dir(), "token")
    try:
        with open(path, encoding="ascii") as f:
            return f.readline().strip()
    except OSError:
        return ""


def normalize_fingerprint(text):
    """A SHA-256 fingerprint as 64 lower-case hex digits, from the forms a user may write.

    Accepts either case, colons between bytes, and a "sha256:" or "SHA256 Fingerprint=" prefix
    (as ``openssl x509 -fingerprint -sha256`` prints it). Raises ValueError otherwise.
    """
    t = text.strip()
    for prefix in ("SHA256 Fingerprint=", "sha256 Fingerprint=", "sha256:", "SHA256:"):
        if t.startswith(prefix):
            t = t[len(prefix):]
            break
    t = t.replace(":", "").lower()
    if len(t) != 64 or any(c not in "0123456789abcdef" for c in t):
        raise ValueError(f"bad certificate fingerprint {text!r}: expected 64 hex digits "
                         "(as `panolocd token` prints them)")
    return t


def default_fingerprint():
    """$PANOLOC_FINGERPRINT, else None."""
    return os.environ.get("PANOLOC_FINGERPRINT") or None


def local_fingerprint(data_dir=None):
    """The fingerprint of DATA_DIR/tls.crt (the local daemon's certificate), else None."""
    path = os.path.join(data_dir or default_data_dir(), "tls.crt")
    try:
        with open(path, encoding="ascii") as f:
            pem = f.read(16 * 1024)
        return hashlib.sha256(ssl.PEM_cert_to_DER_cert(pem)).hexdigest()
    except (OSError, ValueError):
        return None


def _is_loopback(sock):
    try:
        address = ipaddress.ip_address(sock.getpeername()[0].split("%")[0])
    except (OSError, ValueError):
        return False
    if getattr(address, "ipv4_mapped", None):
        address = address.ipv4_mapped
    return address.is_loopback


class _TlsSocket:
    """TLS over a connected socket through memory BIOs, so that one thread may read while
    others write (one SSL object must not be used by two threads at once)."""

    def __init__(self, sock, expected, where, timeout):
        self._sock = sock
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
        ctx.minimum_version = ssl.TLSVersion.TLSv1_3
        # The certificate is self-signed: it is checked against the pinned fingerprint below.
        ctx.check_hostname = False
        ctx.verify_mode = ssl.CERT_NONE
        self._in = ssl.MemoryBIO()
        self._out = ssl.MemoryBIO()
        self._tls = ctx.wrap_bio(self._in, self._out, server_side=False)
        self._lock = threading.Lock()  # the SSL object
        self._send_lock = threading.Lock()  # the socket's sending side, in order
        sock.settimeout(timeout)
        try:
            while True:
                try:
                    self._tls.do_handshake()
                    self._flush()
                    break
                except ssl.SSLWantReadError:
                    self._flush()
                    data = sock.recv(65536)
                    if not data:
                        raise EOFError("the daemon closed the connection")
                    self._in.write(data)
        except (OSError, EOFError, ssl.SSLError) as e:
            raise PanolocError(
                api.Status.UNAVAILABLE,
                f"TLS handshake with {where} failed: {e} (a daemon listening on loopback, or "
                "started with --insecure, speaks plain TCP: leave out the fingerprint)") from None
        sock.settimeout(None)
        got = hashlib.sha256(self._tls.getpeercert(binary_form=True) or b"").hexdigest()
        if got != expected:
            raise PanolocError(
                api.Status.UNAUTHENTICATED,
                f"the certificate of {where} has SHA-256 fingerprint {got}, expected {expected}: "
                "not the daemon that was pinned, or its key was replaced; not connecting "
                "(`panolocd token` on the robot prints its fingerprint)")

    def _flush(self):
        data = self._out.read()
        if data:
            self._sock.sendall(data)

    def _send_pending(self):
        """With self._lock held: takes what TLS has to send and sends it after releasing the
        lock (so that the reader can go on while the socket blocks), in order."""
        data = self._out.read()
        if not data:
            self._lock.release()
            return
        self._send_lock.acquire()
        self._lock.release()
        try:
            self._sock.sendall(data)
        finally:
            self._send_lock.release()

    def sendall(self, data):
        self._lock.acquire()
        try:
            view = memoryview(data)
            while view:
                view = view[self._tls.write(view):]
        except BaseException:
            self._lock.release()
            raise
        self._send_pending()

    def recv(self, n):
        while True:
            self._lock.acquire()
            try:
                data = self._tls.read(n)
            except ssl.SSLWantReadError:
                data = None
            except ssl.SSLZeroReturnError:
                data = b""
            except BaseException:
                self._lock.release()
                raise
            self._send_pending()  # e.g. an answer to a key update
            if data is not None:
                return data
            data = self._sock.recv(65536)
            if not data:
                return b""
            with self._lock:
                self._in.write(data)

    def setsockopt(self, *args):
        self._sock.setsockopt(*args)

    def settimeout(self, t):
        self._sock.settimeout(t)

    def shutdown(self, how):
        self._sock.shutdown(how)

    def close(self):
        self._sock.close()


def _encode_varint(n):
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _frame(envelope):
    payload = envelope.SerializeToString()
    return _encode_varint(len(payload)) + payload


class _Track:
    __slots__ = ("progress", "result")

    def __init__(self):
        self.progress = collections.deque(maxlen=256)
        self.result = None


class Goal:
    """A goal the daemon accepted (calibrate, learn spot, go to).

    ``progress()`` iterates its GoalProgress events until it ends; ``result()`` waits for
    the final GoalInfo; ``cancel()`` asks the daemon to stop it.
    """

    def __init__(self, client, goal_id, kind, name=""):
        self._client = client
        self.id = goal_id
        self.kind = kind
        self.name = name

    def __repr__(self):
        return f"Goal(id={self.id}, kind={self.kind!r}, name={self.name!r})"

    def progress(self, timeout=None):
        """Yields each GoalProgress until the goal's result arrives.

        ``timeout``: seconds to wait in all (None: no limit); raises PanolocError
        DEADLINE_EXCEEDED when it runs out.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            item = self._client._next_goal_item(self.id, deadline)
            if isinstance(item, api.GoalProgress):
                yield item
            else:
                return

    def result(self, timeout=None):
        """Waits for the final GoalInfo (state SUCCEEDED, CANCELED or ABORTED)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            item = self._client._next_goal_item(self.id, deadline)
            if isinstance(item, api.GoalInfo):
                return item

    def done(self):
        """True once the result has arrived."""
        return self._client._goal_done(self.id)

    def cancel(self):
        """Asks the daemon to cancel the goal; its result (CANCELED) follows."""
        req = api.Request()
        req.cancel_goal.goal_id = self.id
        self._client._call(req, "cancel")

    def info(self):
        """The goal's state as the daemon has it now (GetGoalResult)."""
        return self._client.goal_result(self.id)


class Client:
    """A connection to panolocd. Thread-safe; use ``connect()`` to make one."""

    def __init__(self, host="127.0.0.1", port=DEFAULT_PORT, token=None, data_dir=None,
                 timeout=10.0, client_name="panoloc-python", fingerprint=None, insecure=False):
        self.timeout = timeout
        if token is None:
            token = default_token(data_dir)
        pin = normalize_fingerprint(fingerprint) if fingerprint else None
        self._lock = threading.Condition()
        self._pending = {}
        self._next_id = 1
        self._events = collections.deque(maxlen=4096)
        self._goals = collections.OrderedDict()
        self._closed_reason = None
        try:
            sock = socket.create_connection((host, port), timeout=timeout)
        except OSError as e:
            raise PanolocError(api.Status.UNAVAILABLE,
                               f"cannot connect to panolocd at {host}:{port}: {e}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # TLS when a fingerprint is given, and beyond loopback unless told otherwise.
        self.tls = bool(pin) or (not insecure and not _is_loopback(sock))
        if self.tls:
            if not pin:
                pin = local_fingerprint(data_dir)
            if not pin:
                sock.close()
                raise PanolocError(
                    api.Status.UNAUTHENTICATED,
                    f"{host}:{port} is beyond loopback, where panolocd speaks TLS: give the "
                    "fingerprint of its certificate (fingerprint=, $PANOLOC_FINGERPRINT; "
                    "`panolocd token` on the robot prints it), or insecure=True for a daemon "
                    "started with --insecure")
            try:
                sock = _TlsSocket(sock, pin, f"{host}:{port}", timeout)
            except PanolocError:
                sock.close()
                raise
        self._sock = sock
        self._sock.settimeout(None)
        self._send_lock = threading.Lock()
        self._reader = threading.Thread(target=self._read_loop, name="panoloc-reader", daemon=True)
        self._reader.start()
        req = api.Request()
        req.hello.api_major = API_MAJOR
        req.hello.api_minor = API_MINOR
        req.hello.token = token or ""
        req.hello.client_name = client_name
        try:
            self.hello = self._call(req, "hello").hello
        except PanolocError:
            self.close()
            raise

    # ---- lifetime ----

    def close(self):
        with self._lock:
            if self._closed_reason is None:
                self._closed_reason = "closed by the client"
            self._lock.notify_all()
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def connected(self):
        with self._lock:
            return self._closed_reason is None

    @property
    def instance_id(self):
        """The daemon run's id from the handshake ("" from a daemon older than API 1.4)."""
        return self.hello.daemon_instance_id

    # ---- requests ----

    def status(self):
        req = api.Request()
        req.get_status.SetInParent()
        return self._call(req, "status").get_status

    def spots(self):
        """The learned spots, a list of SpotInfo sorted by name."""
        req = api.Request()
        req.list_spots.SetInParent()
        return list(self._call(req, "spots").spots.spots)

    def targets(self):
        """The memorised targets, a list of TargetInfo sorted by name."""
        req = api.Request()
        req.list_targets.SetInParent()
        return list(self._call(req, "targets").targets.targets)

    def calibrate(self):
        req = api.Request()
        req.start_goal.calibrate.SetInParent()
        return self._start_goal(req, "calibrate", "")

    def learn_spot(self, name, at=None):
        """Learns a spot here; ``at=(x, y)`` gives its position in metres (map frame)."""
        req = api.Request()
        req.start_goal.learn_spot.name = name
        if at is not None:
            req.start_goal.learn_spot.position.x_m = float(at[0])
            req.start_goal.learn_spot.position.y_m = float(at[1])
        return self._start_goal(req, "learn_spot", name)

    def goto(self, name):
        """Walks to a memorised target (or a learned spot) of that name."""
        req = api.Request()
        req.start_goal.go_to.name = name
        return self._start_goal(req, "goto", name)

    def memorize(self, name, overwrite=False, timeout=None):
        """Memorises a target here and returns its TargetInfo.

        A request, not a goal: the daemon answers after a couple of robot seconds (and a turn
        in place with position method "mcl"), so the default timeout is six times the
        client's.
        """
        req = api.Request()
        req.memorize_target.name = name
        req.memorize_target.overwrite = overwrite
        return self._call(req, "memorize", timeout or 6 * self.timeout).target

    def goal_result(self, goal_id):
        """GoalInfo of one of the daemon's last 64 goals."""
        req = api.Request()
        req.get_goal_result.goal_id = goal_id
        return self._call(req, "goal_result").goal

    def goal(self, goal_id):
        """A Goal handle for a goal started elsewhere (subscribes to GOALS to follow it)."""
        info = self.goal_result(goal_id)
        if info.state in _FINAL_STATES:
            with self._lock:
                self._track(goal_id).result = info
        else:
            self.subscribe(["goals"])
            info2 = self.goal_result(goal_id)  # it may have finished before the subscription
            if info2.state in _FINAL_STATES:
                with self._lock:
                    self._track(goal_id).result = info2
        return Goal(self, goal_id, api.GoalInfo.Kind.Name(info.kind).lower(), info.name)

    def cancel(self, goal_id):
        req = api.Request()
        req.cancel_goal.goal_id = goal_id
        self._call(req, "cancel")

    def rename_spot(self, name, new_name):
        req = api.Request()
        req.rename_spot.name = name
        req.rename_spot.new_name = new_name
        return self._call(req, "rename_spot").spot

    def forget_spot(self, name):
        req = api.Request()
        req.forget_spot.name = name
        self._call(req, "forget_spot")

    def rename_target(self, name, new_name):
        req = api.Request()
        req.rename_target.name = name
        req.rename_target.new_name = new_name
        return self._call(req, "rename_target").target

    def forget_target(self, name):
        req = api.Request()
        req.forget_target.name = name
        self._call(req, "forget_target")

    def export_spot(self, name):
        """The spot file (bytes) of a learned spot (docs/storage.md, "Export file")."""
        req = api.Request()
        req.export_spot.name = name
        return self._call(req, "export_spot").export_spot.file

    def import_spot(self, data, name=""):
        """Stores a spot file (bytes from export_spot) under its own name or ``name``."""
        req = api.Request()
        req.import_spot.file = bytes(data)
        req.import_spot.name = name
        return self._call(req, "import_spot").spot

    def sim_teleport(self, x_m, y_m, heading_deg):
        """Fake robot only: moves the robot without telling the odometry (world frame)."""
        req = api.Request()
        req.sim_teleport.x_m = float(x_m)
        req.sim_teleport.y_m = float(y_m)
        req.sim_teleport.heading_deg = float(heading_deg)
        return self._call(req, "sim_teleport").sim_pose

    def sim_advance(self, seconds, timeout=None):
        """Fake robot only: lets ``seconds`` of robot time pass (the daemon localizing as
        usual; with ``panolocd --lockstep`` the only way time passes between goals) and
        returns the true pose then. ``timeout`` (wall seconds) defaults to 10 s plus ten
        times ``seconds``."""
        req = api.Request()
        req.sim_advance.seconds = float(seconds)
        wait = timeout if timeout is not None else 10.0 + 10.0 * float(seconds)
        return self._call(req, "sim_advance", timeout=wait).sim_pose

    def sim_pose(self):
        """Fake robot only: the true pose (world frame)."""
        req = api.Request()
        req.sim_true_pose.SetInParent()
        return self._call(req, "sim_pose").sim_pose

    def clear_fault(self):
        req = api.Request()
        req.clear_fault.SetInParent()
        self._call(req, "clear_fault")

    def subscribe(self, topics):
        """Replaces this session's subscriptions: names from bearing, pose, state, goals,
        particles."""
        req = api.Request()
        req.subscribe.SetInParent()  # an empty list unsubscribes
        for t in topics:
            if t not in _TOPICS:
                raise ValueError(f"unknown topic {t!r}; expected some of {', '.join(_TOPICS)}")
            req.subscribe.topics.append(_TOPICS[t])
        self._call(req, "subscribe")

    def watch(self, topics=("bearing", "pose", "state", "goals"), timeout=None):
        """Subscribes to ``topics`` and yields each Event as it comes.

        ``timeout``: stop after this many seconds without an event (None: never). Ends when
        the connection is lost (raises PanolocError UNAVAILABLE).
        """
        self.subscribe(topics)
        while True:
            with self._lock:
                deadline = None if timeout is None else time.monotonic() + timeout
                while not self._events:
                    if self._closed_reason is not None:
                        raise PanolocError(api.Status.UNAVAILABLE, self._closed_reason, "watch")
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return
                    self._lock.wait(left)
                event = self._events.popleft()
            yield event

    # ---- internals ----

    def _start_goal(self, req, what, name):
        goal_id = self._call(req, what).start_goal.goal_id
        with self._lock:
            self._track(goal_id)
        return Goal(self, goal_id, what, name)

    def _track(self, goal_id):
        track = self._goals.get(goal_id)
        if track is None:
            while len(self._goals) >= 128:
                self._goals.popitem(last=False)
            track = self._goals[goal_id] = _Track()
        return track

    def _goal_done(self, goal_id):
        with self._lock:
            return self._track(goal_id).result is not None

    def _next_goal_item(self, goal_id, deadline):
        with self._lock:
            while True:
                track = self._track(goal_id)
                if track.progress:
                    return track.progress.popleft()
                if track.result is not None:
                    return track.result
                if self._closed_reason is not None:
                    raise PanolocError(api.Status.UNAVAILABLE,
                                       f"connection lost while waiting for goal {goal_id}: "
                                       f"{self._closed_reason}")
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise PanolocError(api.Status.DEADLINE_EXCEEDED,
                                       f"goal {goal_id} did not finish in time")
                self._lock.wait(left)

    def _call(self, req, what, timeout=None):
        timeout = self.timeout if timeout is None else timeout
        with self._lock:
            if self._closed_reason is not None:
                raise PanolocError(api.Status.UNAVAILABLE, f"not connected ({self._closed_reason})",
                                   what)
            rid = self._next_id
            self._next_id += 1
            self._pending[rid] = None
        req.id = rid
        env = api.Envelope()
        env.request.CopyFrom(req)
        try:
            with self._send_lock:
                self._sock.sendall(_frame(env))
        except OSError as e:
            with self._lock:
                self._pending.pop(rid, None)
            raise PanolocError(api.Status.UNAVAILABLE, f"cannot send: {e}", what) from None
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._pending.get(rid) is None:
                if self._closed_reason is not None:
                    self._pending.pop(rid, None)
                    raise PanolocError(api.Status.UNAVAILABLE,
                                       f"connection lost ({self._closed_reason})", what)
                left = deadline - time.monotonic()
                if left <= 0:
                    self._pending.pop(rid, None)
                    raise PanolocError(api.Status.DEADLINE_EXCEEDED,
                                       f"no reply within {timeout:g} s", what)
                self._lock.wait(left)
            reply = self._pending.pop(rid)
        if reply.status.code != api.Status.OK:
            raise PanolocError(reply.status.code, reply.status.message, what)
        return reply

    def _read_exact(self, n):
        chunks = []
        while n:
            chunk = self._sock.recv(min(n, 65536))
            if not chunk:
                raise EOFError("the daemon closed the connection")
            chunks.append(chunk)
            n -= len(chunk)
        return b"".join(chunks)

    def _read_frame(self):
        length, shift = 0, 0
        for _ in range(10):
            byte = self._read_exact(1)[0]
            length |= (byte & 0x7F) << shift
            if not byte & 0x80:
                break
            shift += 7
        else:
            raise ValueError("bad frame length from the daemon")
        if length > MAX_FRAME_BYTES:
            raise ValueError(f"frame of {length} bytes from the daemon exceeds the 1 MiB cap")
        env = api.Envelope()
        env.ParseFromString(self._read_exact(length))
        return env

    def _read_loop(self):
        reason = "connection lost"
        try:
            while True:
                env = self._read_frame()
                kind = env.WhichOneof("kind")
                with self._lock:
                    if kind == "reply":
                        rid = env.reply.id
                        if rid in self._pending:
                            self._pending[rid] = env.reply
                        elif rid == 0 and env.reply.status.code != api.Status.OK:
                            reason = (api.Status.Code.Name(env.reply.status.code) + ": "
                                      + env.reply.status.message)
                    elif kind == "event":
                        self._deliver_event(env.event)
                    self._lock.notify_all()
        except (OSError, EOFError, ValueError) as e:
            if reason == "connection lost":
                reason = f"connection lost: {e}"
        with self._lock:
            if self._closed_reason is None:
                self._closed_reason = reason
            self._lock.notify_all()

    def _deliver_event(self, event):
        body = event.WhichOneof("body")
        if body == "goal_progress":
            self._track(event.goal_progress.goal_id).progress.append(event.goal_progress)
        elif body == "goal_result":
            self._track(event.goal_result.goal_id).result = event.goal_result
        self._events.append(event)


def connect(address=None, token=None, data_dir=None, timeout=10.0, client_name="panoloc-python",
            fingerprint=None, insecure=False):
    """Connects and performs the handshake.

    ``address``: "HOST:PORT" (default $PANOLOC_CONNECT, else 127.0.0.1:7878). ``token``: the
    daemon's token (default $PANOLOC_TOKEN, else DATA_DIR/token; ``data_dir`` defaults to
    $PANOLOC_DATA_DIR, else ~/.local/share/panoloc). Without a token a daemon on loopback
    still accepts the client (docs/protocol.md, "Handshake").

    ``fingerprint``: the SHA-256 fingerprint of the daemon's certificate (`panolocd token`
    prints it; default $PANOLOC_FINGERPRINT). Given, the connection is TLS and a daemon with
    another certificate is refused (PanolocError UNAUTHENTICATED naming both). Without it a
    daemon beyond loopback is reached over TLS pinned to DATA_DIR/tls.crt, one on loopback over
    plain TCP. ``insecure=True``: plain TCP beyond loopback (a daemon started with --insecure).
    """
    if fingerprint is None:
        fingerprint = default_fingerprint()
    address = address or os.environ.get("PANOLOC_CONNECT") or f"127.0.0.1:{DEFAULT_PORT}"
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"bad address {address!r}: expected HOST:PORT")
    host = host.strip("[]")
    return Client(host, int(port), token=token, data_dir=data_dir, timeout=timeout,
                  client_name=client_name, fingerprint=fingerprint, insecure=insecure)
