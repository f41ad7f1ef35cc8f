"""A render's output in object storage (``--out s3://...``): the checks and the tidying that
:mod:`hoilgen.workers` does for a local folder, over a :class:`hoilgen.storage.Bucket`.

A shard there is visible only once published (its root ``zarr.json`` copied last, see
:mod:`hoilgen.storage`). What a render may find under its prefix: published shards, partials
(``.shard-NNNNN.zarr.PID-TOKEN.partial``) and shards whose publish was cut short (no root
``zarr.json``). ``--resume`` and ``--overwrite`` remove the last two and keep or replace the first, as
in a local folder; anything else under a shard's name is refused before anything is deleted. Object
stores have no locks: a render holds a lease object under the prefix instead (:mod:`hoilgen.bucket_lock`),
so two renders of the same shards into one prefix are refused as in a local folder.
"""

from __future__ import annotations

from hoilgen.errors import UserError
from hoilgen.plan import RunOptions
from hoilgen.shard_names import format_in, key_in_shard, parse
from hoilgen.shards import FORMAT
from hoilgen.storage import ROOT_METADATA, Bucket, open_bucket


def prepare(url: str) -> Bucket:
    """The bucket prefix of ``--out``, proven writable (one line if it is not)."""
    bucket = open_bucket(url)
    bucket.check_writable()
    return bucket


def entries(bucket: Bucket, k: int, n: int) -> list[tuple[str, int, str]]:
    """``(name, index, kind)`` of part ``k/n``'s entries: kind ``shard`` (published), ``partial`` (a
    partial, or a shard whose publish was cut short)."""
    found = []
    for name in bucket.names():
        parsed = parse(name)
        if parsed and parsed[0] % n == k - 1:
            index, kind = parsed
            if kind == "shard" and not bucket.has(f"{name}/{ROOT_METADATA}"):
                kind = "partial"
            found.append((name, index, "shard" if kind == "shard" else "partial"))
    return found


def not_ours(bucket: Bucket, name: str, kind: str) -> str | None:
    """Why ``name`` is not a shard hoilgen wrote (or was writing); None if it is."""
    keys = bucket.keys(name)
    foreign = sorted(k for k in keys if not key_in_shard(k))
    if foreign:
        return f"{bucket.child(name)} is not a hoil shard: it holds {foreign[0]}"
    found = format_in(bucket.read(f"{name}/{ROOT_METADATA}")) if ROOT_METADATA in keys else None
    if found != FORMAT and not (kind == "partial" and found is None):
        return f"{bucket.child(name)} is not a hoil shard (its zarr.json does not say format {FORMAT!r})"
    return None


def claim_leftovers(bucket: Bucket, k: int, n: int, options: RunOptions) -> dict[int, str]:
    """Check what part ``k/n`` finds under the prefix and, for ``--resume`` / ``--overwrite``, remove
    partials and cut-short publishes. Returns this part's published shards by index (their URLs)."""
    leftovers = entries(bucket, k, n)
    for name, _, kind in leftovers:
        problem = not_ours(bucket, name, kind)
        if problem:
            raise UserError(f"{problem}; hoilgen deletes only what it wrote: move it out of {bucket.url} "
                            "or use another --out")
    if leftovers and not (options.resume or options.overwrite):
        raise UserError(f"{bucket.url} already holds shards of a render ({leftovers[0][0]}, ...); "
                        "pass --resume to continue it or --overwrite to replace it")
    for name, _, kind in leftovers:
        if kind == "partial":
            bucket.remove(name)
    return {index: bucket.child(name) for name, index, kind in leftovers if kind == "shard"}


def remove_partials(bucket: Bucket, indices: set[int]) -> None:
    """Remove the partials of ``indices`` (left by this run's failed or retried writers)."""
    for name, index, kind in entries(bucket, 1, 1):
        if kind == "partial" and index in indices and not_ours(bucket, name, kind) is None:
            bucket.remove(name)
