"""What ``hoilgen datasets`` lists: every dataset name, its procedural profile (body family of the
real release, frame rate, subjects, objects, actions) and, for the five real datasets, what the
reader expects under ``--root`` (from the reader's own module)."""

from __future__ import annotations

from dataclasses import dataclass

from hoilgen.sources.procedural.actions import DESCRIPTIONS
from hoilgen.sources.procedural.profiles import MIX_RATIOS, PROFILES
from hoilgen.sources.registry import DATASETS, reader_class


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
    procedural: bool = True  # False: only the user's release can be rendered (--root required)


def root_layout(name: str) -> str | None:
    """The reader's description of the release folder ``--root`` names (None: no reader)."""
    reader = reader_class(name)
    return None if reader is None else reader.root_layout


def _profile_info(profile) -> DatasetInfo:
    return DatasetInfo(
        name=profile.name, title=profile.title, family=profile.family, fps=profile.fps,
        subjects=len(profile.subjects), females=profile.subjects.count("female"), objects=tuple(profile.objects),
        actions=profile.actions, notes=profile.notes, root_layout=root_layout(profile.name),
    )


def dataset_infos() -> list[DatasetInfo]:
    """Every dataset name in the documented order (``registry.dataset_names``), the mixture last."""
    infos = [_profile_info(p) for p in PROFILES.values() if p.name in DATASETS]
    infos.append(DatasetInfo(
        name="amass", title="AMASS motion capture (human motion without objects; release only)",
        family="smplh", fps=30.0, subjects=0, females=0, objects=(), actions=(),
        notes="resampled to 30 fps by default (quaternion slerp)", root_layout=root_layout("amass"),
        procedural=False,
    ))
    infos += [_profile_info(p) for p in PROFILES.values() if p.name not in DATASETS]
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
        if info.procedural:
            lines.append(f"  frames:   {info.fps:g} fps; body: open SMPL-family body (release: {info.family}); "
                         f"{info.subjects} subjects ({info.females} female)")
        else:
            lines.append(f"  frames:   {info.fps:g} fps; body: your {info.family} files or the open body")
        if info.objects:
            shown = info.objects if detail or len(info.objects) <= 12 else info.objects[:12] + ("...",)
            lines.append(f"  objects:  {len(info.objects)}: {', '.join(shown)}")
        if info.actions:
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
                         + ("without it: procedural" if info.procedural else "required"))
    return "\n".join(lines)
