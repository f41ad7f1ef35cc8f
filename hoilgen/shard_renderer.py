"""One process's render of shards: :class:`ShardTask` (a shard, all it needs in a fresh process) and
:class:`Renderer` (the source and body models, opened once per process and reused for each task)."""

from __future__ import annotations

import errno
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hoilgen import render, storage
from hoilgen.errors import UserError
from hoilgen.plan import RenderConfig, ShardPlan, open_source
from hoilgen.sensors import Sensor
from hoilgen.sources.base import Source


@dataclass(frozen=True)
class ShardTask:
    """One shard for one worker: everything needed to render it from scratch in a fresh process."""

    config: RenderConfig
    sensor: dict[str, Any]
    plan: ShardPlan
    path: storage.Target
    generator: dict[str, Any]
    replace: bool = False  # a shard of an earlier render is at ``path``: swap it out once this one is complete


class Renderer:
    """One process's render of one configuration: the source and body models, opened once and
    reused for every shard the process renders (sources are deterministic, so reuse changes nothing)."""

    def __init__(self, config: RenderConfig, source: Source | None = None) -> None:
        self.config = config
        self.source = source or open_source(config)
        self.models = render.BodyModels(config.body_model)

    def __call__(self, task: ShardTask, on_progress: Callable[[int], None] | None = None) -> render.ShardStats:
        if task.config != self.config:
            raise ValueError("this Renderer belongs to another configuration")
        sensor = Sensor.from_dict(task.sensor)
        tick = (lambda: on_progress(1)) if on_progress else None
        try:
            return render.render_shard(self.source, task.plan, self.config, sensor, task.path, task.generator,
                                       tick, models=self.models, overwrite=task.replace)
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                raise UserError(f"disk full writing {task.path}") from None
            if isinstance(exc, FileExistsError):
                raise UserError(str(exc)) from None
            raise
