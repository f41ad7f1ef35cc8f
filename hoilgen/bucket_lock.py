"""Render leases in object storage: what ``flock`` does for a local folder (:mod:`hoilgen.workers`), for a
render whose ``--out`` is a bucket prefix.

Object stores have no locks, but they have create-only writes (S3's ``If-None-Match: *``, GCS's
``ifGenerationMatch=0``; fsspec's ``pipe_file(..., mode="create")``): of two renders creating the same
object, one fails. A render holds a lease object under its prefix — ``.hoil-render.lock`` for a whole
render, ``.hoil-render-part-K-of-N.lock`` for part ``K/N`` — holding its owner and an expiry time, and
renews it every :data:`RENEW_EVERY_S` from a background thread; it deletes it when it ends. The rules are
the local folder's: a whole render runs alone; parts of one split (same ``N``) run side by side, each part
once; a whole render and a part, or parts of two splits, never share a prefix.

A render killed outright cannot delete its lease. A lease not renewed for :data:`LEASE_TTL_S` seconds is
stale: the next render deletes it and takes its place (clocks of the machines involved must agree to well
within that). A render whose own lease was taken over (it stalled for longer than that) learns it at the
end and says so, since another render may have written the same shards.
"""

from __future__ import annotations

import json
import re
import secrets
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from hoilgen.errors import UserError
from hoilgen.storage import Bucket

LEASE_TTL_S = 120.0  # a lease older than this without renewal is stale
RENEW_EVERY_S = 20.0  # the holder renews its lease this often
WHOLE = ".hoil-render.lock"
PART = re.compile(r"^\.hoil-render-part-(\d+)-of-(\d+)\.lock$")


def lease_name(k: int, n: int) -> str:
    """The lease object of part ``k/n`` (``1/1``: the whole render)."""
    return WHOLE if n == 1 else f".hoil-render-part-{k}-of-{n}.lock"


class BucketLease:
    """Hold part ``k/n``'s lease on ``bucket`` for a ``with`` block (one line if another render holds a
    conflicting one). ``clock`` and the timings are there for tests."""

    def __init__(self, bucket: Bucket, k: int, n: int, *, clock: Callable[[], float] = time.time,
                 ttl_s: float = LEASE_TTL_S, renew_every_s: float = RENEW_EVERY_S) -> None:
        self.bucket, self.k, self.n = bucket, int(k), int(n)
        self.name = lease_name(k, n)
        self.owner = f"{socket.gethostname()}:{secrets.token_hex(6)}"
        self._clock, self._ttl, self._renew_every = clock, float(ttl_s), float(renew_every_s)
        self._stop = threading.Event()
        self._lost = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> BucketLease:
        self._check_others()
        if not self._create():
            held = self._read(self.name)
            if held is not None and not self._stale(held):
                raise UserError(self._busy(self.name, held))
            self.bucket.fs.rm_file(self.bucket.path(self.name))  # stale: the render that held it is gone
            if not self._create():
                raise UserError(self._busy(self.name, self._read(self.name)))
        try:
            self._check_others()  # a conflicting lease created meanwhile: one of the two gives way
        except UserError:
            self._release()
            raise
        self._thread = threading.Thread(target=self._renew, name=f"lease {self.name}", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._release()
        if self._lost.is_set() and exc_type is None:
            raise UserError(f"{self.bucket.child(self.name)}: this render's lease was taken over while it ran "
                            f"(it stalled for over {self._ttl:g} s); check the shards with hoilgen validate")

    def _conflicts(self, name: str) -> bool:
        if name == self.name:
            return False
        if name == WHOLE:
            return True
        match = PART.match(name)
        return bool(match) and (self.n == 1 or int(match.group(2)) != self.n)

    def _check_others(self) -> None:
        for name in self.bucket.names():
            if self._conflicts(name):
                held = self._read(name)
                if held is not None and not self._stale(held):
                    raise UserError(self._busy(name, held))

    def _content(self) -> bytes:
        return json.dumps({"owner": self.owner, "part": [self.k, self.n],
                           "expires": self._clock() + self._ttl}).encode()

    def _create(self) -> bool:
        try:
            self.bucket.fs.pipe_file(self.bucket.path(self.name), self._content(), mode="create")
        except OSError as exc:  # FileExistsError, or the store's refusal of a create-only write (S3: 412)
            try:
                taken = self.bucket.has(self.name)
            except OSError:
                taken = False
            if taken:
                return False
            raise UserError(f"cannot write the render lease {self.bucket.child(self.name)}: {exc}") from None
        return True

    def _read(self, name: str) -> dict[str, Any] | None:
        """A lease's content (None if it is gone); one line for an object there that is not a lease."""
        try:
            data = self.bucket.read(name)
        except FileNotFoundError:
            return None
        try:
            held = json.loads(data)
            float(held["expires"])
            str(held["owner"])
        except (ValueError, TypeError, KeyError):
            raise UserError(f"{self.bucket.child(name)} is not a hoil render lease; move it out of "
                            f"{self.bucket.url} or use another --out") from None
        return held

    def _stale(self, held: dict[str, Any]) -> bool:
        return float(held["expires"]) < self._clock()

    def _busy(self, name: str, held: dict[str, Any] | None) -> str:
        who = "another render" if held is None else f"another render ({held['owner']})"
        return (f"{self.bucket.url} is being rendered into by {who}: it holds {name}; wait for it to end, "
                f"or if it was killed, for its lease to go stale ({self._ttl:g} s)")

    def _renew(self) -> None:
        while not self._stop.wait(self._renew_every):
            try:
                held = self._read(self.name)
            except UserError:
                held = None
            if held is None or held["owner"] != self.owner:
                self._lost.set()
                return
            try:
                self.bucket.write(self.name, self._content())
            except OSError:
                continue  # a failed renewal is retried; the lease stays valid until it expires

    def _release(self) -> None:
        try:
            held = self._read(self.name)
        except UserError:
            return
        if held is not None and held["owner"] == self.owner:
            self.bucket.fs.rm_file(self.bucket.path(self.name))
