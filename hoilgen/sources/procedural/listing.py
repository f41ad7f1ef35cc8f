"""What ``hoilgen datasets`` lists: every dataset name, its procedural profile (body family of the
real release, frame rate, subjects, objects, actions) and, for the five real datasets, what the
reader expects under ``--root`` (from the reader's own module)."""

from __future__ import annotations

from dataclasses import dataclass

from hoilgen.sources.procedural.actions import DESCRIPTIONS
from hoilgen.sources.procedural.profiles import MIX_RATIOS, PROFILES


@dataclass(frozen=True)
class DatasetInfo:
    """One ``--dataset`` name as ``hoilgen datasets`` shows it."""

    name: str
    title: str
    family: str  # body family of the real release (procedural frames use the open SMPL-family body)
    fps: float
    subjects: int
    females: int
    objects: tuple[str, ...]
    actions: tuple[str, ...]
    notes: str
    root_layout: str | None  # what --root must hold; None: procedural only


def root_layout(name: str) -> str | None:
    """The reader's description of the release folder ``--root`` names (None: no reader)."""
    if name == "behave":
        from hoilgen.sources.behave import ROOT_LAYOUT
    elif name == "chairs":
        from hoilgen.sources.chairs import ROOT_LAYOUT
    elif name == "hodome":
        from hoilgen.sources.hodome import ROOT_LAYOUT
    elif name == "omomo":
        from hoilgen.sources.omomo import ROOT_LAYOUT
    elif name == "intercap":
        from hoilgen.sources.intercap import ROOT_LAYOUT
    else:
        return None
    return ROOT_LAYOUT


def dataset_infos() -> list[DatasetInfo]:
    """Every dataset name in the documented order, the mixture last."""
    infos = [
        DatasetInfo(
            name=p.name, title=p.title, family=p.family, fps=p.fps, subjects=len(p.subjects),
            females=p.subjects.count("female"), objects=tuple(p.objects), actions=p.actions, notes=p.notes,
            root_layout=root_layout(p.name),
        )
        for p in PROFILES.values()
    ]
    mix = " : ".join(f"{name} {ratio}" for name, ratio in MIX_RATIOS.items())
    infos.append(DatasetInfo(
        name="mix", title=f"the paper's pre-training mixture, sequences interleaved {mix}", family="mixed",
        fps=30.0, subjects=sum(len(PROFILES[n].subjects) for n in MIX_RATIOS),
        females=sum(PROFILES[n].subjects.count("female") for n in MIX_RATIOS), objects=(),
        actions=tuple(dict.fromkeys(a for n in MIX_RATIOS for a in PROFILES[n].actions)),
        notes="every profile generated at 30 fps; object names are <dataset>/<object>", root_layout=None,
    ))
    return infos


def format_datasets(infos: list[DatasetInfo], detail: bool = False) -> str:
    """The listing as text: one block per dataset; ``detail`` adds objects, action descriptions
    and the ``--root`` layout."""
    lines: list[str] = []
    for info in infos:
        lines.append(f"{info.name}: {info.title}")
        lines.append(f"  frames:   {info.fps:g} fps; body: open SMPL-family body (release: {info.family}); "
                     f"{info.subjects} subjects ({info.females} female)")
        if info.objects:
            shown = info.objects if detail or len(info.objects) <= 12 else info.objects[:12] + ("...",)
            lines.append(f"  objects:  {len(info.objects)}: {', '.join(shown)}")
        lines.append(f"  actions:  {', '.join(info.actions)}")
        if detail:
            for action in info.actions:
                lines.append(f"    {action}: {DESCRIPTIONS[action]}")
        if info.notes:
            lines.append(f"  notes:    {info.notes}")
        if info.root_layout is None:
            lines.append("  --root:   none (procedural only)")
        elif detail:
            lines.append("  --root:   the release folder, laid out as")
            lines.extend(f"    {row}" for row in info.root_layout.rstrip().splitlines())
        else:
            lines.append("  --root:   the release folder (hoilgen datasets --detail shows its layout); "
                         "without it: procedural")
    return "\n".join(lines)
