"""Read a recording back with rerun's own reader (rerun.chunk.RrdReader, rerun-sdk 0.46)."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

from plot_train.plot.rerun_recording import TIMELINE


@dataclass
class Recording:
    """What a .rrd holds: ``rows[entity][component]`` = {frame: value} (static rows under frame None),
    and the blueprint's views as (class identifier, origin) plus its root container kinds."""

    rows: dict[str, dict[str, dict]] = field(default_factory=lambda: defaultdict(lambda: defaultdict(dict)))
    views: list[tuple[str, str]] = field(default_factory=list)
    containers: list[int] = field(default_factory=list)

    @property
    def entities(self) -> set[str]:
        return set(self.rows)

    def frames(self, entity: str) -> list[int]:
        return sorted({f for comp in self.rows[entity].values() for f in comp if f is not None})

    def at(self, entity: str, component: str, frame: int | None):
        return self.rows[entity][component].get(frame)


def read_recording(path) -> Recording:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    out = Recording()
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        frames = batch.column(TIMELINE).to_pylist() if TIMELINE in batch.schema.names else [None] * batch.num_rows
        for name in batch.schema.names:
            if ":" not in name:  # row ids and timelines
                continue
            for f, v in zip(frames, batch.column(name).to_pylist()):
                if v is not None:
                    out.rows[chunk.entity_path][name][f] = v
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            d = chunk.to_record_batch().to_pydict()
            if "ViewBlueprint:class_identifier" in d:
                out.views.append((d["ViewBlueprint:class_identifier"][-1][0], d["ViewBlueprint:space_origin"][-1][0]))
            if "ContainerBlueprint:container_kind" in d:
                out.containers.append(d["ContainerBlueprint:container_kind"][-1][0])
    return out
