"""Dataset readers: indexing OMOMO-sized joblib files, and frames/s of a 30 fps BEHAVE sequence.

``omomo_index``: the lazy restricted reader (arrays located, not read: the index holds no array
data) against reading every array (ours, eager) and against ``joblib.load`` when joblib is
installed, on the same file in one run; then one sequence's arrays read on demand. Both parse
the pickle structure in pure Python (so BUILD can be intercepted), which dominates with a warm
page cache; laziness saves the array bytes (memory, and cold reads of multi-GB files). ``behave_30fps``: a sequence through the reader with a model of SMPL-H size (6,890 vertices,
52 joints): the per-sequence ground fit (LBS of up to 120 frames) and the frames that follow.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from hoilgen.sources import joblib_pickle
from hoilgen.sources.behave import BehaveSource
from tests.helpers.datasets import dump_joblib, model_dir, write_behave


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _array_bytes(value) -> int:
    """Bytes of numpy array data held in a loaded structure (ArrayRefs hold none)."""
    if isinstance(value, np.ndarray):
        return value.nbytes
    if isinstance(value, dict):
        return sum(_array_bytes(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(_array_bytes(v) for v in value)
    return 0


def _omomo_like(n_sequences: int, n_frames: int, rng: np.random.Generator) -> dict:
    return {i: {"seq_name": f"sub{i % 17 + 1}_largebox_{i:03d}", "gender": "male", "betas": rng.normal(size=(1, 16)),
                "trans": rng.normal(size=(n_frames, 3)), "root_orient": rng.normal(size=(n_frames, 3)),
                "pose_body": rng.normal(size=(n_frames, 63)), "obj_rot": rng.normal(size=(n_frames, 3, 3)),
                "obj_trans": rng.normal(size=(n_frames, 3, 1)), "obj_scale": rng.normal(size=n_frames),
                "obj_com_pos": rng.normal(size=(n_frames, 3)), "trans2joint": rng.normal(size=3)} for i in range(n_sequences)}


def run(quick: bool) -> dict:
    rng = np.random.default_rng(0)
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        n_seq, n_frames = (300, 200) if quick else (2000, 300)
        path = dump_joblib(_omomo_like(n_seq, n_frames, rng), root / "train_diffusion_manip_seq_joints24.p")
        lazy = _median_s(lambda: joblib_pickle.load(path, lazy=True), 3)
        eager = _median_s(lambda: joblib_pickle.load(path), 3)
        refs = [v for record in joblib_pickle.load(path, lazy=True).values() for v in record.values()
                if isinstance(v, joblib_pickle.ArrayRef)]
        one = _median_s(lambda: [r.read() for r in refs[:10]], 5)  # one sequence's arrays, on demand
        index = {"sequences": n_seq, "file_mb": round(path.stat().st_size / 1e6, 1), "lazy_s": round(lazy, 3),
                 "eager_s": round(eager, 3), "eager_over_lazy": round(eager / lazy, 2),
                 "lazy_array_mb_held": round(_array_bytes(joblib_pickle.load(path, lazy=True)) / 1e6, 3),
                 "eager_array_mb_held": round(_array_bytes(joblib_pickle.load(path)) / 1e6, 1),
                 "one_sequence_read_ms": round(1e3 * one, 2)}
        try:
            import joblib

            reference = _median_s(lambda: joblib.load(path), 3)
            index.update(joblib_load_s=round(reference, 3), joblib_over_lazy=round(reference / lazy, 2))
        except ImportError:
            index["joblib_load_s"] = None
        out["omomo_index"] = index

        models = model_dir(root / "models", "smplh", ("male",), n_vertices=6890, n_faces=13776)
        n = 150 if quick else 900
        write_behave(root / "behave", models, rng, {"Date01_Sub01_boxlarge_hand": n}, release="30fps", objects=("boxlarge",))
        start = time.perf_counter()
        source = BehaveSource(root / "behave", models)
        ref = source.sequences()[0]
        construct = time.perf_counter() - start
        start = time.perf_counter()
        frames = source.frames(ref)
        next(frames)
        first = time.perf_counter() - start
        start = time.perf_counter()
        rest = sum(1 for _ in frames)
        per_frame = (time.perf_counter() - start) / max(rest, 1)
        out["behave_30fps"] = {"frames": n, "construct_s": round(construct, 3), "ground_fit_and_first_frame_s": round(first, 3),
                               "per_frame_ms": round(1e3 * per_frame, 4), "frames_per_s_incl_fit": round(n / (first + per_frame * rest), 1)}
    return out
