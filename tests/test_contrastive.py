import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from hoil_model.contrastive import (
    FIR_PARTS, HOICL, PART_GROUP, PART_REGION, REGION_NAMES, TargetedSupCon, hmlc_loss, hypersphere_targets,
    part_hierarchy, same_label, subsample_per_class, supcon_loss, water_fill_cap,
)


def _z(n: int, d: int = 8, seed: int = 0) -> torch.Tensor:
    return F.normalize(torch.randn(n, d, generator=torch.Generator().manual_seed(seed), dtype=torch.float64), dim=1)


def _supcon_reference(z: torch.Tensor, labels: list[int], tau: float, tau_base: float) -> float:
    """Khosla et al.'s formula written as plain loops (anchors need a positive and a negative)."""
    n = len(labels)
    losses = []
    for i in range(n):
        pos = [j for j in range(n) if j != i and labels[j] == labels[i]]
        neg = [j for j in range(n) if labels[j] != labels[i]]
        if not pos or not neg:
            continue
        den = sum(math.exp(float(z[i] @ z[k]) / tau) for k in range(n) if k != i)
        terms = [float(z[i] @ z[j]) / tau - math.log(den) for j in pos]
        losses.append(-(tau / tau_base) * sum(terms) / len(pos))
    return sum(losses) / len(losses)


def test_supcon_matches_a_loop_reference():
    z = _z(9)
    labels = [0, 0, 1, 1, 1, 2, 0, 1, 3]  # class 2 and 3 are singletons: those anchors drop out
    got = supcon_loss(z, same_label(torch.tensor(labels)), tau=0.1, tau_base=0.07)
    assert got.item() == pytest.approx(_supcon_reference(z, labels, 0.1, 0.07), rel=1e-9)


def test_supcon_with_a_mask_matrix_matches_labels():
    z = _z(6, seed=3)
    labels = torch.tensor([0, 1, 0, 1, 2, 2])
    mask = labels[:, None] == labels[None, :]
    assert supcon_loss(z, mask).item() == pytest.approx(supcon_loss(z, same_label(labels)).item())


def test_supcon_gradient_pulls_positives_together_and_pushes_negatives_apart():
    labels = torch.tensor([0, 0, 0, 1, 1, 1, 2, 2])
    raw = torch.randn(8, 6, generator=torch.Generator().manual_seed(1), requires_grad=True)
    pos = same_label(labels) & ~torch.eye(8, dtype=torch.bool)
    neg = ~same_label(labels)

    def stats():
        z = F.normalize(raw.detach(), dim=1)
        s = z @ z.T
        return s[pos].mean().item(), s[neg].mean().item()

    pos0, neg0 = stats()
    opt = torch.optim.SGD([raw], lr=0.05)
    for _ in range(30):
        opt.zero_grad()
        supcon_loss(F.normalize(raw, dim=1), same_label(labels)).backward()
        opt.step()
    pos1, neg1 = stats()
    assert pos1 > pos0 + 0.1
    assert neg1 < neg0 - 0.1


@pytest.mark.parametrize("labels", [[], [3], [1, 1, 1, 1], [0, 1, 2, 3]])
def test_supcon_degenerate_batches_give_a_differentiable_zero(labels):
    raw = torch.randn(len(labels), 4, requires_grad=True)
    loss = supcon_loss(F.normalize(raw, dim=1), same_label(torch.tensor(labels, dtype=torch.long)))
    loss.backward()
    assert loss.item() == 0.0
    assert torch.isfinite(raw.grad).all()


def test_supcon_identical_embeddings_do_not_produce_nan():
    raw = torch.ones(6, 4, requires_grad=True)
    loss = supcon_loss(F.normalize(raw, dim=1), same_label(torch.tensor([0, 0, 0, 1, 1, 1])))
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(raw.grad).all()
    assert loss.item() == pytest.approx(math.log(5), rel=1e-5)  # every log p_ij = -log 5


def test_hmlc_reduces_to_supcon_when_there_are_two_levels():
    z = _z(12, seed=5)
    labels = torch.tensor([0, 0, 1, 1, 2, 2, 0, 1, 2, 3, 3, 0])
    two = torch.stack([labels, torch.arange(12)], dim=1)
    ref = supcon_loss(z, same_label(labels))
    assert hmlc_loss(z, two).item() == pytest.approx(math.e / 2 * ref.item(), rel=1e-9)


def test_hmlc_hmce_takes_the_running_max_over_finer_levels():
    z = _z(10, seed=2)
    coarse = torch.tensor([0, 0, 0, 0, 0, 1, 1, 1, 1, 1])
    fine = torch.tensor([0, 0, 1, 1, 2, 3, 3, 4, 4, 4])
    labels = torch.stack([coarse, fine, torch.arange(10)], dim=1)
    l1 = supcon_loss(z, same_label(fine)).item()  # level 1: same (coarse, fine) = same fine
    l2 = supcon_loss(z, same_label(coarse)).item()
    expected = (math.exp(1.0) * l1 + math.exp(0.5) * max(l1, l2)) / 3
    assert hmlc_loss(z, labels, variant="hmce").item() == pytest.approx(expected, rel=1e-9)
    assert hmlc_loss(z, labels, variant="hmc").item() == pytest.approx((math.e * l1 + math.exp(0.5) * l2) / 3, rel=1e-9)
    assert hmlc_loss(z, labels, variant="hce").item() == pytest.approx((l1 + max(l1, l2)) / 3, rel=1e-9)


def test_hierarchy_tables_are_consistent_with_smpl_sides():
    assert len(PART_REGION) == len(PART_GROUP) == 26
    flip = [0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22]
    for part in range(24):
        name, mirrored = REGION_NAMES[PART_REGION[part]], REGION_NAMES[PART_REGION[flip[part]]]
        assert mirrored == name.replace("left", "@").replace("right", "left").replace("@", "right")
    for part in FIR_PARTS:
        assert REGION_NAMES[PART_REGION[part]].endswith(("hand", "foot"))
    labels = part_hierarchy(torch.tensor([0, 20, 24, 25]))
    assert labels.tolist() == [[0, 0, 0, 0], [0, 6, 20, 1], [1, 10, 24, 2], [2, 11, 25, 3]]


def test_hypersphere_targets_form_a_regular_simplex_and_are_deterministic():
    t = hypersphere_targets(10, 16, steps=400, seed=3)
    again = hypersphere_targets(10, 16, steps=400, seed=3)
    assert torch.equal(t, again)
    cos = (t @ t.T)[~torch.eye(10, dtype=torch.bool)]
    assert torch.allclose(t.norm(dim=1), torch.ones(10), atol=1e-6)
    assert cos.max().item() == pytest.approx(-1 / 9, abs=2e-3)


def test_tsc_assignment_is_a_permutation_that_follows_the_centroids():
    tsc = TargetedSupCon(6, 8, assign_every=1, target_steps=300, momentum=0.0)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    labels = torch.arange(6).repeat(4)
    tsc.train()
    tsc(tsc.targets[perm][labels] + 0.01 * torch.randn(24, 8), labels)
    assert sorted(tsc.assignment.tolist()) == list(range(6))
    assert torch.equal(tsc.assignment, perm)
    assert int(tsc.steps) == 1


def test_tsc_loss_prefers_embeddings_at_their_targets_and_eval_freezes_state():
    tsc = TargetedSupCon(4, 8, target_steps=300)
    tsc.eval()
    labels = torch.tensor([0, 0, 1, 1, 2, 2, 3, 3])
    at_targets = tsc(tsc.targets[labels], labels)
    shuffled = tsc(tsc.targets[(labels + 1) % 4], labels)
    assert at_targets.item() < shuffled.item()
    assert int(tsc.steps) == 0 and torch.count_nonzero(tsc.centroids) == 0
    single = tsc(tsc.targets[[0, 0, 0]], torch.tensor([0, 0, 0]))
    assert torch.isfinite(single) and single.item() > 0  # the other targets still act as negatives


def test_water_fill_cap_and_subsampling():
    assert water_fill_cap(np.array([10, 1000, 1000]), 256, 400) == 195
    assert water_fill_cap(np.array([10, 20]), 256, 4096) == 256
    labels = torch.tensor([0] * 5 + [1] * 500 + [2] * 300 + [7] * 40)
    idx = subsample_per_class(labels, 100, 220, torch.Generator().manual_seed(0))
    counts = torch.bincount(labels[idx], minlength=8)
    assert counts[0] == 5 and counts[7] == 40 and counts[1] == counts[2] <= 100
    assert len(idx) <= 220 and len(idx) == len(torch.unique(idx))
    again = subsample_per_class(labels, 100, 220, torch.Generator().manual_seed(0))
    other = subsample_per_class(labels, 100, 220, torch.Generator().manual_seed(1))
    assert torch.equal(idx, again) and not torch.equal(idx, other)
    assert len(subsample_per_class(labels[:0], 10, 10, torch.Generator())) == 0


def _points(n_per_part: int = 20, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    part = torch.arange(26).repeat_interleave(n_per_part)
    contact = torch.where(torch.rand(len(part), generator=gen) < 0.3, 1, 0)
    contact[part == 25] = 255
    z = F.normalize(torch.randn(len(part), 16, generator=gen), dim=1).requires_grad_(True)
    return z, part, contact


def test_hoicl_combines_its_terms_and_skips_zero_weights():
    z, part, contact = _points()
    loss = HOICL(16, hmlc=0.05, tsc=0.05, fir=1.0, hoc=1.0, tsc_target_steps=200)
    out = loss(z, part, contact)
    assert set(out) == {"hmlc", "tsc", "fir", "hoc", "total"}
    expected = 0.05 * out["hmlc"] + 0.05 * out["tsc"] + out["fir"] + out["hoc"]
    assert out["total"].item() == pytest.approx(expected.item(), rel=1e-6)
    out["total"].backward()
    assert torch.isfinite(z.grad).all() and z.grad.abs().sum() > 0
    only_fir = HOICL(16, hmlc=0, tsc=0, fir=1.0, hoc=0)
    assert only_fir.tsc is None
    assert set(only_fir(z, part, contact)) == {"fir", "total"}


def test_hoicl_fir_and_hoc_see_only_their_point_sets():
    z, part, contact = _points()
    loss = HOICL(16, hmlc=0, tsc=0, fir=1.0, hoc=1.0).eval()
    base = loss(z, part, contact)
    other = z.detach().clone()
    unrelated = ~torch.isin(part, torch.tensor(FIR_PARTS + (24,))) & (contact != 1)
    other[unrelated] = F.normalize(torch.randn(int(unrelated.sum()), 16), dim=1)
    moved = loss(other, part, contact)
    assert moved["fir"].item() == pytest.approx(base["fir"].item())
    assert moved["hoc"].item() == pytest.approx(base["hoc"].item())


def test_hoicl_without_object_points_is_zero_not_nan():
    z, part, contact = _points()
    keep = part != 24
    out = HOICL(16, hmlc=0.05, tsc=0, fir=1.0, hoc=1.0)(z[keep], part[keep], contact[keep])
    assert out["fir"].item() == 0.0 and out["hoc"].item() == 0.0
    assert torch.isfinite(out["total"]) and out["hmlc"].item() > 0


def test_hoicl_subsample_stream_is_seeded_per_step():
    z, part, contact = _points(40)
    a, b = HOICL(16, tsc=0, max_per_class=8, seed=4), HOICL(16, tsc=0, max_per_class=8, seed=4)
    first = [a(z, part, contact)["hmlc"].item() for _ in range(2)]
    assert first == [b(z, part, contact)["hmlc"].item() for _ in range(2)]
    assert first[0] != first[1]  # a new subsample on the next training step


def test_supcon_stays_in_full_precision_under_autocast():
    z = _z(16, seed=7).float()
    labels = torch.arange(16) % 3
    ref = supcon_loss(z, same_label(labels))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = supcon_loss(z.bfloat16(), same_label(labels))
    assert low.dtype == torch.float32
    assert low.item() == pytest.approx(supcon_loss(z.bfloat16().float(), same_label(labels)).item(), rel=1e-6)
    assert abs(low.item() - ref.item()) < 0.05
