"""Clothing, hair and shoes: per-person surface offsets along the body's vertex normals.

The body model is a nude (or skin-tight) surface; real pedestrians are wider by their garments' ease
(the room between body and cloth) and the cloth's thickness. A person's outfit is drawn once per
sequence (:func:`draw_outfit`): an upper garment, a lower garment, maybe a hood, a hair style and shoes,
each with a radial offset in metres drawn uniformly from the garment's range. :func:`surface_offsets`
turns it into one offset per vertex, measured on the rest mesh (where hair and a hood sit, how a skirt
flares, which foot faces are soles), smoothed across part borders; :func:`clothe` moves the posed
vertices along their normals by it. Rays hit the clothed surface and its points keep the part of the
body face underneath (the mesh topology is unchanged); contact stays computed on the bare body.

Offsets are circumference ease / 2 pi plus the fabric's thickness. Sources (values approx.):

- Ease at bust/chest: blouses and shirts 6-10 cm, jackets 10-14 cm, coats 14-18 cm (Aldrich, *Metric
  Pattern Cutting for Women's Wear*, 6th ed. 2015, block ease tables; Armstrong, *Patternmaking for
  Fashion Design*, 5th ed. 2010: minimum bust ease 2-4 in, jackets 4-5 in, coats 5-6 in).
- Trousers: hip ease 4-6 cm, jeans 2-4 cm (Aldrich 2015, trouser blocks); straight legs hang 1-3 cm off
  the calf.
- Fabric: shirting 0.2-0.4 mm, denim 0.6-1 mm, knitwear 2-4 mm, wool coating 3-6 mm (Kadolph, *Textiles*,
  11th ed. 2010); a down puffer adds 2-5 cm per side (notes on garment ease, realism.md section 4).
- Heavy outdoor clothing widens shoulders by about 40 mm (Pheasant & Haslegrave, *Bodyspace*, 3rd ed.
  2006, clothing corrections); shoes add 25 mm (men) / 45 mm (women) to stature there, mostly sole and
  heel: soles are not modelled (the body is not lifted), only the upper's 0.8-1.5 cm around the foot.
- Hair: short 0.3-1.5 cm, medium 1.5-3 cm, long 2-5 cm over the crown and back of the head (assumed from
  hair-fibre packing; no survey), plus a long-hair layer over the neck and upper back.

The shares of garments are assumptions for temperate-weather street clothing (:data:`UPPER`,
:data:`LOWER`, ...), not survey data; they are stated so a user can change them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from hoilgen.body.normals import vertex_normals

# SMPL parts (the vertex part labels of every body family).
PELVIS, L_THIGH, R_THIGH, SPINE1, L_SHIN, R_SHIN, SPINE2, L_FOOT, R_FOOT, SPINE3 = range(10)
L_TOES, R_TOES, NECK, L_COLLAR, R_COLLAR, HEAD, L_UPPER_ARM, R_UPPER_ARM, L_FOREARM, R_FOREARM = range(10, 20)
HEAD_JOINT = 15
N_PARTS = 24
TORSO = (SPINE1, SPINE2, SPINE3, L_COLLAR, R_COLLAR)
UPPER_ARMS = (L_UPPER_ARM, R_UPPER_ARM)
FOREARMS = (L_FOREARM, R_FOREARM)
THIGHS = (L_THIGH, R_THIGH)
SHINS = (L_SHIN, R_SHIN)
FEET = (L_FOOT, R_FOOT, L_TOES, R_TOES)
UP_AXIS, FORWARD_AXIS = 1, 2  # SMPL rest frame: y up, facing +z
SMOOTHING_STEPS = 4  # one-ring averaging passes that soften steps at part borders (about 4 cm)


@dataclass(frozen=True)
class Garment:
    """A garment kind: the radial offset range (metres, ``(low, high)``) it gives each body region."""

    name: str
    regions: tuple[tuple[tuple[int, ...], tuple[float, float]], ...]


def _cm(low: float, high: float) -> tuple[float, float]:
    return (low / 100.0, high / 100.0)


UPPER: dict[str, tuple[Garment, float]] = {  # garment, share
    "t-shirt": (Garment("t-shirt", ((TORSO, _cm(0.8, 2.0)), (UPPER_ARMS, _cm(0.6, 1.5)))), 0.30),
    "shirt": (Garment("shirt", ((TORSO, _cm(1.0, 2.0)), (UPPER_ARMS, _cm(0.8, 1.8)), (FOREARMS, _cm(0.6, 1.5)))), 0.15),
    "sweater": (Garment("sweater", ((TORSO, _cm(1.2, 2.5)), (UPPER_ARMS, _cm(1.0, 2.0)), (FOREARMS, _cm(0.8, 1.8)),
                                    ((NECK,), _cm(0.2, 0.8)))), 0.12),
    "jacket": (Garment("jacket", ((TORSO, _cm(2.0, 3.5)), (UPPER_ARMS, _cm(1.5, 3.0)), (FOREARMS, _cm(1.2, 2.5)),
                                  ((NECK,), _cm(0.5, 1.5)), ((PELVIS,), _cm(0.5, 1.5)))), 0.25),
    "coat": (Garment("coat", ((TORSO, _cm(2.5, 4.5)), (UPPER_ARMS, _cm(2.0, 3.5)), (FOREARMS, _cm(1.5, 3.0)),
                              ((NECK,), _cm(1.0, 2.0)), ((PELVIS,), _cm(2.0, 4.0)), (THIGHS, _cm(2.0, 4.0)))), 0.10),
    "puffer": (Garment("puffer", ((TORSO, _cm(3.5, 6.0)), (UPPER_ARMS, _cm(3.0, 5.0)), (FOREARMS, _cm(2.5, 4.0)),
                                  ((NECK,), _cm(1.5, 3.0)), ((PELVIS,), _cm(1.5, 3.0)))), 0.08),
}
LOWER: dict[str, tuple[Garment, float, float]] = {  # garment, share among men, share among women
    "jeans": (Garment("jeans", (((PELVIS,), _cm(0.5, 1.2)), (THIGHS, _cm(0.5, 1.5)), (SHINS, _cm(0.6, 1.8)))),
              0.45, 0.35),
    "trousers": (Garment("trousers", (((PELVIS,), _cm(0.8, 1.8)), (THIGHS, _cm(1.0, 2.5)), (SHINS, _cm(1.0, 2.5)))),
                 0.42, 0.30),
    "shorts": (Garment("shorts", (((PELVIS,), _cm(0.8, 1.5)), (THIGHS, _cm(1.0, 2.5)))), 0.13, 0.10),
    "skirt": (Garment("skirt", (((PELVIS,), _cm(1.0, 2.0)), (THIGHS, _cm(1.0, 2.0)))), 0.0, 0.25),
}
SKIRT_FLARE = _cm(2.0, 8.0)  # extra offset at the hem (knee), growing linearly down from the hip joints
HAIR: dict[str, tuple[tuple[float, float], float, float]] = {  # offset range, share among men, among women
    "none": ((0.0, 0.0), 0.12, 0.01),
    "short": (_cm(0.3, 1.5), 0.70, 0.24),
    "medium": (_cm(1.5, 3.0), 0.13, 0.30),
    "long": (_cm(2.0, 5.0), 0.05, 0.45),
}
LONG_HAIR_BACK = _cm(0.5, 2.0)  # long hair lying over the neck and the upper back
HOOD_SHARE = 0.35  # of sweaters, jackets, coats and puffers
HOOD_UP_SHARE = 0.2  # of hoods
HOOD_DOWN = _cm(3.0, 6.0)  # a hood folded on the back of the neck and shoulders
HOOD_UP = _cm(1.5, 3.0)  # over the head, beside the hair
SHOES = _cm(0.8, 1.5)  # the upper around the foot (soles not modelled: see the module docstring)


@dataclass(frozen=True)
class Outfit:
    """One person's clothing: the garment names and the offsets drawn for them (metres)."""

    upper: str
    lower: str
    hood: str  # "none", "down" or "up"
    hair: str
    part_offsets: np.ndarray = field(repr=False)  # (24,) garment offset per body part
    skirt_flare: float = 0.0
    hair_offset: float = 0.0
    hair_back: float = 0.0
    hood_offset: float = 0.0
    shoes: float = 0.0

    def describe(self) -> dict[str, Any]:
        """The outfit as plain JSON values (for a shard's ``sequences`` metadata)."""
        return {"upper": self.upper, "lower": self.lower, "hood": self.hood, "hair": self.hair,
                "torso_offset_m": round(float(self.part_offsets[SPINE2]), 4),
                "thigh_offset_m": round(float(self.part_offsets[L_THIGH] + self.skirt_flare), 4),
                "hair_offset_m": round(self.hair_offset, 4), "shoes_offset_m": round(self.shoes, 4)}


def _pick(rng: np.random.Generator, names: list[str], shares: list[float]) -> str:
    p = np.asarray(shares, dtype=np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def draw_outfit(rng: np.random.Generator, sex: str) -> Outfit:
    """Draw an outfit for a person of ``sex`` (``"male"``, ``"female"``; anything else mixes both)."""
    column = {"male": 0, "female": 1}.get(sex)
    upper = _pick(rng, list(UPPER), [share for _, share in UPPER.values()])
    lower_shares = [(m if column == 0 else w if column == 1 else 0.5 * (m + w)) for _, m, w in LOWER.values()]
    lower = _pick(rng, list(LOWER), lower_shares)
    hair_shares = [(m if column == 0 else w if column == 1 else 0.5 * (m + w)) for _, m, w in HAIR.values()]
    hair = _pick(rng, list(HAIR), hair_shares)
    offsets = np.zeros(N_PARTS)
    for garment in (UPPER[upper][0], LOWER[lower][0]):
        for parts, (low, high) in garment.regions:
            value = rng.uniform(low, high)
            offsets[list(parts)] = np.maximum(offsets[list(parts)], value)  # a coat over trousers: the larger
    hood = "none"
    if upper in ("sweater", "jacket", "coat", "puffer") and rng.random() < HOOD_SHARE:
        hood = "up" if rng.random() < HOOD_UP_SHARE else "down"
    hood_range = {"none": (0.0, 0.0), "down": HOOD_DOWN, "up": HOOD_UP}[hood]
    return Outfit(
        upper=upper, lower=lower, hood=hood, hair=hair, part_offsets=offsets,
        skirt_flare=float(rng.uniform(*SKIRT_FLARE)) if lower == "skirt" else 0.0,
        hair_offset=float(rng.uniform(*HAIR[hair][0])),
        hair_back=float(rng.uniform(*LONG_HAIR_BACK)) if hair == "long" else 0.0,
        hood_offset=float(rng.uniform(*hood_range)),
        shoes=float(rng.uniform(*SHOES)),
    )


def surface_offsets(outfit: Outfit, rest_vertices: np.ndarray, rest_joints: np.ndarray, vertex_parts: np.ndarray,
                    faces: np.ndarray) -> np.ndarray:
    """Offset of every vertex along its normal (V,), metres, measured on the T-posed rest mesh.

    Garments give their parts' offsets; a skirt flares linearly from the hips to the knees; hair covers
    the head above the brow and behind the ears (the face stays bare), long hair the neck and upper back
    too; a hood folded down lies behind the neck and shoulders, one pulled up over the head; shoes wrap
    the feet but not their soles. The field is then averaged over mesh neighbours (a few passes) so part
    borders give slopes, not steps.
    """
    v = np.asarray(rest_vertices, dtype=np.float64)
    joints = np.asarray(rest_joints, dtype=np.float64)
    parts = np.asarray(vertex_parts)
    offsets = outfit.part_offsets[parts].astype(np.float64)

    if outfit.skirt_flare > 0.0:
        hip_y = 0.5 * (joints[L_THIGH, UP_AXIS] + joints[R_THIGH, UP_AXIS])
        knee_y = 0.5 * (joints[L_SHIN, UP_AXIS] + joints[R_SHIN, UP_AXIS])
        depth = np.clip((hip_y - v[:, UP_AXIS]) / max(hip_y - knee_y, 1e-6), 0.0, 1.0)
        offsets += np.where(np.isin(parts, THIGHS), outfit.skirt_flare * depth, 0.0)

    head = joints[HEAD_JOINT]
    on_head = parts == HEAD
    brow = head[UP_AXIS] + 0.06  # the hairline in front, about the forehead's top
    above = np.clip((v[:, UP_AXIS] - brow) / 0.03, 0.0, 1.0)
    behind = np.clip((head[FORWARD_AXIS] - 0.02 - v[:, FORWARD_AXIS]) / 0.03, 0.0, 1.0)
    hair_cover = np.where(on_head, np.maximum(above, behind), 0.0)
    offsets = np.maximum(offsets, outfit.hair_offset * hair_cover)
    if outfit.hair_back > 0.0:
        neck_back = np.isin(parts, (NECK, SPINE3)) & (v[:, FORWARD_AXIS] < joints[NECK, FORWARD_AXIS])
        offsets = np.where(neck_back, np.maximum(offsets, outfit.hair_back), offsets)
    if outfit.hood == "down":
        fold = np.isin(parts, (NECK, SPINE3, L_COLLAR, R_COLLAR)) & (v[:, FORWARD_AXIS] < joints[NECK, FORWARD_AXIS])
        offsets = np.where(fold, offsets + outfit.hood_offset, offsets)
    elif outfit.hood == "up":
        hooded = on_head & (np.maximum(above, behind) > 0.0)
        offsets = np.where(hooded, offsets + outfit.hood_offset, offsets)

    normals = vertex_normals(v, faces)
    sole = normals[:, UP_AXIS] < -0.5
    offsets = np.where(np.isin(parts, FEET) & ~sole, np.maximum(offsets, outfit.shoes), offsets)
    return smooth(offsets, faces, len(v), SMOOTHING_STEPS)


def smooth(values: np.ndarray, faces: np.ndarray, n_vertices: int, steps: int) -> np.ndarray:
    """``steps`` passes of averaging each vertex's value with its mesh neighbours' (the one ring)."""
    f = np.asarray(faces, dtype=np.int64)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0], np.arange(n_vertices)])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2], np.arange(n_vertices)])
    adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    adjacency.data[:] = 1.0  # duplicate edges count once
    weights = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    out = np.asarray(values, dtype=np.float64)
    for _ in range(steps):
        out = (adjacency @ out) / weights
    return out


def clothe(vertices: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The clothed surface: ``vertices`` (..., V, 3) moved ``offsets`` (..., V) metres along ``normals``."""
    return np.asarray(vertices) + np.asarray(normals) * np.asarray(offsets)[..., None]
