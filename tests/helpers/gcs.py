"""A Google Cloud Storage endpoint on 127.0.0.1 for tests: ``gcp-storage-emulator`` (in memory), reached with
gcsfs exactly as a bucket in the cloud would be (the endpoint from ``STORAGE_EMULATOR_HOST``).

gcsfs decides at import whether to route through its experimental gRPC client (zonal buckets), which the
emulator does not speak: importing this module before gcsfs switches that off for the process."""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Iterator
from unittest import mock

os.environ.setdefault("GCSFS_EXPERIMENTAL_ZB_HNS_SUPPORT", "false")


@contextlib.contextmanager
def gcs_endpoint(bucket: str = "hoil") -> Iterator[str]:
    """Start the emulator on a free port of 127.0.0.1 with ``bucket``, point gcsfs at it; yields ``gs://bucket``.
    The environment and gcsfs's cached clients are restored afterwards."""
    from gcp_storage_emulator.server import create_server

    logging.getLogger("gcp_storage_emulator").setLevel(logging.ERROR)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    import gcsfs
    from gcsfs.core import GCSFileSystem

    if gcsfs.GCSFileSystem is not GCSFileSystem:
        raise RuntimeError("gcsfs was imported with its experimental gRPC route on: import tests.helpers.gcs first")
    server = create_server("127.0.0.1", port, in_memory=True, default_bucket=bucket)
    server.start()
    with mock.patch.dict(os.environ, {"STORAGE_EMULATOR_HOST": f"http://127.0.0.1:{port}"}):
        gcsfs.GCSFileSystem.clear_instance_cache()
        try:
            yield f"gs://{bucket}"
        finally:
            gcsfs.GCSFileSystem.clear_instance_cache()
            server.stop()
