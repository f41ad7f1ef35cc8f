"""A real S3 endpoint on 127.0.0.1 for tests and benchmarks: moto's server mode, reached with s3fs
exactly as a bucket in the cloud would be (credentials and endpoint from the environment)."""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from unittest import mock


@contextlib.contextmanager
def s3_endpoint(bucket: str = "hoil") -> Iterator[str]:
    """Start moto's S3 server on a free port of 127.0.0.1, point AWS_* at it, create ``bucket``; yields
    ``s3://bucket``. The environment and s3fs's cached clients are restored afterwards."""
    from moto.server import ThreadedMotoServer
    from s3fs import S3FileSystem

    logging.getLogger("werkzeug").setLevel(logging.ERROR)  # the server's request log
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    env = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1",
           "AWS_ENDPOINT_URL": f"http://{host}:{port}"}
    with mock.patch.dict(os.environ, env):  # restored on the way out
        S3FileSystem.clear_instance_cache()
        try:
            S3FileSystem().mkdir(bucket)
            yield f"s3://{bucket}"
        finally:
            S3FileSystem.clear_instance_cache()
            server.stop()
