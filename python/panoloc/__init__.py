"""Python client of panolocd, the panoloc daemon (docs/clients.md, docs/protocol.md).

    import panoloc
    with panoloc.connect() as robot:          # 127.0.0.1:7878, token from the data dir
        print(robot.status().state)
        goal = robot.learn_spot("kitchen")
        for progress in goal.progress():
            print(progress.phase, progress.fraction)
        print(goal.result().state)

Messages are the protobuf classes of proto/api.proto (``panoloc.api``).
"""

from panoloc.client import (  # noqa: F401
    API_MAJOR,
    API_MINOR,
    DEFAULT_PORT,
    Client,
    Goal,
    PanolocError,
    connect,
    default_data_dir,
    default_fingerprint,
    default_token,
    local_fingerprint,
    normalize_fingerprint,
)
from panoloc._proto import api_pb2 as api  # noqa: F401
