"""Numpy batch-1 inference in the actor equals the torch networks it mirrors (issue 9)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lesc_core.agent.inference import NumpyGaussianPolicy, NumpyMLP
from lesc_core.agent.networks import mlp


def test_numpy_mlp_matches_torch_and_follows_new_weights() -> None:
    torch.manual_seed(0)
    net = mlp([29, 100, 100, 2]).eval()
    mirror = NumpyMLP(net)
    x = np.random.default_rng(0).normal(size=(64, 29)).astype(np.float32) * 3
    with torch.no_grad():
        want = net(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(mirror(x), want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(mirror(x[0]), want[0], rtol=1e-5, atol=1e-5)
    with torch.no_grad():
        net[0].weight.mul_(-2.0)
        want = net(torch.as_tensor(x)).numpy()
    mirror.sync()
    np.testing.assert_allclose(mirror(x), want, rtol=1e-5, atol=1e-5)
    with pytest.raises(TypeError, match="expected Linear"):
        NumpyMLP(torch.nn.Sequential(torch.nn.ReLU()))


def test_numpy_policy_matches_the_torch_actor() -> None:
    torch.manual_seed(1)
    low, high = np.array([-16.0, -0.25], np.float32), np.array([16.0, 1.0], np.float32)
    pi = NumpyGaussianPolicy(33, low, high, (256, 256))
    with torch.no_grad():
        for p in pi.net.parameters():
            p.normal_(0.0, 0.3)  # away from the init, so tanh and the log-σ clamp both matter
    pi.sync()
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.normal(size=33).astype(np.float32)
        eps = rng.standard_normal(2).astype(np.float32)
        xt = torch.as_tensor(x)[None]
        with torch.no_grad():
            det = pi.net.deterministic(xt)[0].numpy()
            mean, log_std = pi.net.dist_params(xt)
            sto = pi.net.to_env(torch.tanh(mean + log_std.exp() * torch.as_tensor(eps)))[0].numpy()
        # float32 matmuls in another order (numpy's BLAS vs torch, thread splits under load): a CI run saw
        # 1.0e-4 apart at |a| = 9.1 on the ±16 axis, 1.1e-5 relative; the policies agree far below any use
        np.testing.assert_allclose(pi.act(x, True), det, rtol=1e-4, atol=2e-4)
        np.testing.assert_allclose(pi.act(x, False, eps=eps), sto, rtol=1e-4, atol=2e-4)
        a = pi.act(x, False, rng)
        assert a.dtype == np.float32 and np.all(a >= low) and np.all(a <= high)
