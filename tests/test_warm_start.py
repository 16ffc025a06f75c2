"""The warm start of the residual policy at the time-gated primitive (graspgf_drake.residual.warm_start)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from graspgf_drake.residual.composition import compose_action
from graspgf_drake.residual.config import NETWORKS, ResidualConfig
from graspgf_drake.residual.warm_start import fit, teacher_output
from systems.residual_policy import DEFAULT_PRIMITIVE


@pytest.mark.parametrize("mode", ["full", "no_scale", "no_residual"])
def test_teacher_output_composes_to_the_time_gated_primitive(mode):
    """Composed, the teacher's output is 0 before tick horizon - close_steps and a^p from it on."""
    rng = np.random.default_rng(0)
    ap = rng.uniform(-0.9, 0.9, (4, 18))
    ticks = np.array([0, 24, 25, 49])
    a = compose_action(teacher_output(ticks, ap, mode, horizon=50, close_steps=25), ap, mode)
    np.testing.assert_allclose(a[:2], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[2:], ap[2:], atol=1e-12)
    with pytest.raises(ValueError, match="needs a\\^p"):
        teacher_output(ticks, ap, "ppo", 50, 25)


def test_fit_learns_a_gate_from_the_observation():
    """A gate that is a function of one observation entry is learned to > 90 % agreement on held-out
    samples, and the critic's weights are not touched."""
    import torch

    from graspgf_drake.residual.sb3_policy import make_policy
    cfg = ResidualConfig(network=NETWORKS["tiny"])
    torch.manual_seed(0)
    policy = make_policy(cfg)
    critic = {k: v.clone() for k, v in policy.state_dict().items() if k.startswith(("mlp_extractor.critic", "value_net"))}
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (3000, cfg.obs_dim)).astype(np.float32)
    gate = (x[:, 40] > 0).astype(np.float32)  # an entry of the wrist history
    y = np.concatenate([np.repeat(gate[:, None], 18, 1), np.zeros((len(x), 18), np.float32)], 1)
    before = fit(policy, x, y, np.arange(len(x)), epochs=1, lr=0.0, progress=False)
    scores = fit(policy, x, y, np.arange(len(x)), epochs=30, lr=3e-3, progress=False)
    assert scores["val_samples"] == 600 and scores["val_gate_agreement"] > 0.9 > before["val_gate_agreement"] + 0.2
    assert scores["val_mse"] < before["val_mse"] / 2
    after = policy.state_dict()
    assert all(torch.equal(v, after[k]) for k, v in critic.items())


@pytest.mark.skipif(not Path(DEFAULT_PRIMITIVE).exists(), reason="no primitive checkpoint")
def test_warm_start_cli_writes_an_actor_the_policy_loads(object_cache, demo_grasp_file, tmp_path, monkeypatch):
    """End to end on one object (dummy VecEnv, tiny network): teacher rollouts, the fit, an exported
    actor with its primitive beside it that ResidualPolicy loads, the summary with the settings."""
    from graspgf_drake.residual.warm_start import main
    from systems.residual_policy import ResidualPolicy, primitive_of
    data = demo_grasp_file
    out = tmp_path / "warm" / "policy.pt"
    common = ["--data", str(data), "--cache-dir", str(object_cache), "--n-envs", "1", "--vec", "dummy",
              "--network", "tiny", "--no-progress"]
    with pytest.raises(SystemExit):
        main(common + ["--out", str(out), "--close-steps", "0"])
    with pytest.raises(SystemExit):
        main(common + ["--out", str(out), "--no-scale", "--no-residual"])
    assert main(common + ["--out", str(out), "--episodes", "5", "--epochs", "2", "--init-std", "0.2"]) == 0
    summary = json.loads((out.parent / "warm_start.json").read_text())
    assert summary["episodes"] == 5 and summary["samples"] == 250 and summary["val_samples"] == 50
    assert 0.0 <= summary["teacher_success_with_noise"] <= 1.0 and len(summary["epoch_mse"]) == 2
    assert primitive_of(out) == out.parent / "primitive.pt"
    assert (out.parent / "primitive.pt").read_bytes() == Path(DEFAULT_PRIMITIVE).read_bytes()
    pol = ResidualPolicy.from_checkpoint(out)
    assert pol.config.mode == "full" and pol.config.network.points == NETWORKS["tiny"].points
    import torch
    d = torch.load(out, weights_only=False)
    assert d["num_timesteps"] == 0 and d["warm_start"]["samples"] == 250
    assert math.isclose(float(d["actor"]["log_std"].float().exp().mean()), 0.2, rel_tol=1e-3)
    assert (out.parent / "warm_start_gate.png").stat().st_size > 1000

    # the learned "when" of one or more actors on the teacher's states
    prof = tmp_path / "profile"
    with pytest.raises(SystemExit):
        main(common + ["--out", str(prof), "--profile", str(tmp_path / "missing.pt")])
    assert main(common + ["--out", str(prof), "--episodes", "2", "--profile", str(out), str(out)]) == 0
    rows = (prof / "gate.csv").read_text().splitlines()
    assert len(rows) == 51 and rows[0].startswith("tick,") and len(rows[1].split(",")) == 1 + 2 * 3
    assert (prof / "gate.png").stat().st_size > 1000
    # an actor without a^s has no gate: refused, before a single state is collected
    ablation = tmp_path / "no_scale" / "policy.pt"
    assert main(common + ["--out", str(ablation), "--episodes", "2", "--epochs", "1", "--no-scale"]) == 0
    import graspgf_drake.residual.warm_start as warm_start
    monkeypatch.setattr(warm_start, "collect", lambda *a, **k: pytest.fail("states collected for a refused actor"))
    with pytest.raises(SystemExit, match="no_scale"):
        main(common + ["--out", str(prof), "--episodes", "2", "--profile", str(out), str(ablation)])
