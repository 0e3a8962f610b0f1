"""ActorCritic's units: the actor's output unit, PopArt value normalization, old checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from studio.policies.networks import ActorCritic


def _obs(n: int = 64, dim: int = 6) -> torch.Tensor:
    return torch.as_tensor(np.random.default_rng(0).normal(size=(n, dim)), dtype=torch.float32)


def test_act_unit_scales_the_mean_and_the_noise_of_each_action():
    torch.manual_seed(0)
    plain = ActorCritic(6, 3, (8,), init_log_std=0.0, actor_gain=1.0)
    torch.manual_seed(0)
    scaled = ActorCritic(6, 3, (8,), init_log_std=0.0, actor_gain=1.0,
                         act_unit=(0.5, 0.1, 0.01))
    obs = _obs()
    unit = torch.tensor([0.5, 0.1, 0.01])
    assert torch.allclose(scaled.dist(obs).mean, plain.dist(obs).mean * unit)
    assert torch.allclose(scaled.dist(obs).stddev[0], unit)
    # The evaluation action is the same scaled mean, clipped to [-1, 1].
    assert np.allclose(scaled.act(obs.numpy()),
                       np.clip((plain.dist(obs).mean * unit).detach().numpy(), -1, 1), atol=1e-6)
    with pytest.raises(ValueError, match="act_unit"):
        ActorCritic(6, 3, (8,), act_unit=(1.0, 0.0, 1.0))


def test_popart_update_keeps_the_value_and_normalizes_the_targets():
    model = ActorCritic(6, 3, (8,))
    obs = _obs()
    before = model.value(obs).detach().clone()
    returns = torch.as_tensor(np.random.default_rng(1).normal(300.0, 40.0, size=512))
    model.update_value_stats(returns)
    assert float(model.v_mean) == pytest.approx(float(returns.mean()), rel=1e-6)
    assert float(model.v_std) == pytest.approx(float(returns.std(unbiased=False)), rel=1e-4)
    assert torch.allclose(model.value(obs), before, atol=1e-3)
    # A second batch moves the statistics slowly (moving average), V(s) still unchanged.
    mid = model.value(obs).detach().clone()
    model.update_value_stats(returns + 100.0)
    assert float(model.v_mean) == pytest.approx(float(returns.mean()) + 1.0, rel=1e-4)
    assert torch.allclose(model.value(obs), mid, atol=1e-3)


def test_a_state_dict_from_before_the_units_loads_with_unit_scales():
    old = ActorCritic(6, 3, (8,))
    sd = {k: v for k, v in old.state_dict().items() if k not in ActorCritic.OPTIONAL_BUFFERS}
    new = ActorCritic(6, 3, (8,), act_unit=0.1)
    new.load_state_dict(sd)
    obs = _obs()
    assert torch.allclose(new.dist(obs).mean, old.dist(obs).mean)
    assert torch.allclose(new.value(obs), old.value(obs))
    assert int(new.v_updates) == 0
