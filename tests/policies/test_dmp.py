"""The movement-primitive maths against a plain numpy reference."""

import numpy as np
import torch

from lerobot_policy_lcil import dmp


def numpy_basis(phase: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    act = np.exp(-0.5 * ((phase[..., None] - centres) / width) ** 2)
    return act / act.sum(axis=-1, keepdims=True)


def test_basis_matches_numpy_and_sums_to_one():
    centres = dmp.basis_centres(11)
    width = float(centres[1] - centres[0])
    phase = np.linspace(-0.2, 1.3, 57)
    ours = dmp.basis(torch.tensor(phase, dtype=torch.float32), centres).numpy()
    ref = numpy_basis(phase, centres.numpy().astype(np.float64), width)
    assert np.allclose(ours, ref, atol=1e-6)
    assert np.allclose(ours.sum(-1), 1.0, atol=1e-6)
    assert np.allclose(centres.numpy(), np.linspace(-0.1, 1.1, 11))


def test_evaluate_is_the_weighted_sum_per_dof():
    torch.manual_seed(0)
    centres = dmp.basis_centres(7)
    w = torch.randn(3, 7, 4)
    phase = torch.rand(3)
    h = dmp.basis(phase, centres)
    expected = np.einsum("nb,nbd->nd", h.numpy(), w.numpy())
    assert np.allclose(dmp.evaluate(phase, w, centres).numpy(), expected, atol=1e-6)
    phases = torch.rand(3, 5)
    out = dmp.evaluate(phases, w, centres)
    assert out.shape == (3, 5, 4)
    assert np.allclose(out[:, 2].numpy(), dmp.evaluate(phases[:, 2], w, centres).numpy(), atol=1e-6)


def test_a_smooth_trajectory_is_reproduced_by_fitted_weights():
    centres = dmp.basis_centres(11)
    phase = torch.linspace(0, 1, 60)
    target = torch.stack([torch.sin(3 * phase), phase**2, 1 - 0.5 * phase], dim=-1)  # 60, 3
    h = dmp.basis(phase, centres)  # 60, 11
    w = torch.linalg.lstsq(h, target).solution  # 11, 3
    err = (dmp.evaluate(phase[None], w[None], centres)[0] - target).abs().max()
    assert err < 1e-2


def test_far_phases_stay_finite_and_fast_paths_hold():
    centres = dmp.basis_centres(11)
    h = dmp.basis(torch.tensor([-50.0, 80.0]), centres)
    assert torch.isfinite(h).all() and torch.allclose(h.sum(-1), torch.ones(2))
