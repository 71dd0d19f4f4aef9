"""The depth encoder's conv strides: (2, 2, 2) by default, the cheaper (4, 2, 1) opt-in; a
checkpoint builds the strides it records, one from before the setting the (2, 2, 2) it was
trained with (resume, Policy.load, the shipped vision policies), and a warm start across two
strides is refused."""

import pytest
import torch

from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.networks import (
    CONV_STRIDES,
    FAST_CONV_STRIDES,
    LEGACY_CONV_STRIDES,
    ActorCritic,
    DepthEncoder,
    NetworkConfig,
    encoder_strides,
)
from taichi_insect.rl.ppo.policy import Policy
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.trainer import Trainer
from taichi_insect.rl.ppo.warm_start import WarmStart, check_encoder

PPO = PPOConfig(seed=5, total_timesteps=2 * 2 * 4, num_steps=4, save_every=1, num_minibatches=2,
                update_epochs=1)
VISION = {"task": "avoid", "species": ["hoverfly"], "num_envs": 2, "image_size": 8}


def test_new_networks_take_the_default_strides_and_saved_ones_without_the_field_the_old():
    assert NetworkConfig().conv_strides == CONV_STRIDES == (2, 2, 2) and FAST_CONV_STRIDES == (4, 2, 1)
    assert NetworkConfig.from_saved({"hidden": [64]}).conv_strides == LEGACY_CONV_STRIDES == (2, 2, 2)
    assert NetworkConfig.from_saved({"conv_strides": [4, 2, 1]}).conv_strides == (4, 2, 1)
    with pytest.raises(ValueError, match="conv_strides must be three integers in \\[1, 8\\]"):
        NetworkConfig(conv_strides=(2, 2))
    with pytest.raises(ValueError, match="conv_strides"):
        NetworkConfig(conv_strides=(0, 2, 2))


def test_the_new_strides_give_a_32x32_image_the_old_features_shape_at_less_arithmetic():
    """The same 4x4 x 32 feature map and dense layer as (2, 2, 2), so the encoder's outputs and
    parameters have the old shapes (which is also why a checkpoint's strides must be read from
    its settings: its weights would load into either)."""
    old, new = DepthEncoder(32, strides=(2, 2, 2)), DepthEncoder(32, strides=(4, 2, 1))
    x = torch.rand(3, 1, 32, 32)
    assert old.conv(x).shape == new.conv(x).shape == (3, 512)
    shapes = [{k: v.shape for k, v in e.state_dict().items()} for e in (old, new)]
    assert shapes[0] == shapes[1]
    assert encoder_strides(ActorCritic(5, 2, (8,), image_size=32, strides=(4, 2, 1))) == (4, 2, 1)
    assert encoder_strides(ActorCritic(5, 2, (8,))) is None


def test_a_checkpoint_saved_before_the_setting_resumes_and_loads_with_the_old_strides(tmp_path, f32):
    run = tmp_path / "old"
    trainer = Trainer(run, PPO, VISION, NetworkConfig(conv_strides=LEGACY_CONV_STRIDES), progress=False)
    trainer.train(until_iteration=1)
    path = run / "checkpoints" / "latest.pt"
    data = ckpt.load(path)
    del data["network"]["conv_strides"]  # as every checkpoint written before the field
    torch.save(data, path)
    resumed = Trainer.resume(run, progress=False)
    assert resumed.network.conv_strides == (2, 2, 2) and encoder_strides(resumed.model) == (2, 2, 2)
    for k, v in trainer.model.state_dict().items():
        assert torch.equal(v, resumed.model.state_dict()[k]), k
    policy = Policy.load(path, resumed.env)
    assert encoder_strides(policy.model) == (2, 2, 2)


def test_a_checkpoint_of_the_fast_strides_resumes_and_loads_with_them(tmp_path, f32):
    run = tmp_path / "fast"
    trainer = Trainer(run, PPO, VISION, NetworkConfig(conv_strides=FAST_CONV_STRIDES), progress=False)
    assert encoder_strides(trainer.model) == (4, 2, 1)
    trainer.train(until_iteration=1)
    resumed = Trainer.resume(run, progress=False)
    assert resumed.network.conv_strides == (4, 2, 1) and encoder_strides(resumed.model) == (4, 2, 1)
    assert encoder_strides(Policy.load(run, resumed.env).model) == (4, 2, 1)
    assert encoder_strides(Trainer(tmp_path / "new", PPO, VISION, progress=False).model) == (2, 2, 2)


def test_the_shipped_vision_policies_keep_the_strides_they_were_trained_with():
    from test_shipped_policies import policy

    for name in ("hoverfly_avoid_extended.pt", "morpho_avoid_extended.pt"):
        data = ckpt.load(policy(name))
        assert "conv_strides" not in data["network"], name
        assert NetworkConfig.from_saved(data["network"]).conv_strides == (2, 2, 2), name


def test_a_warm_start_across_encoder_strides_is_refused_with_the_setting_to_use():
    old = ActorCritic(5, 2, (8,), image_size=8, strides=(2, 2, 2))
    data = {"model": old.state_dict(), "network": {"hidden": [8]}}  # saved before the field
    new = ActorCritic(5, 2, (8,), image_size=8, strides=(4, 2, 1))
    with pytest.raises(ValueError, match=r"conv strides \[2, 2, 2\].*network.conv_strides=\[2, 2, 2\]"):
        check_encoder(data, new, "old.pt")
    check_encoder(data, ActorCritic(5, 2, (8,), image_size=8, strides=(2, 2, 2)), "old.pt")
    state_only = {"model": ActorCritic(5, 2, (8,)).state_dict(), "network": {}}
    check_encoder(state_only, new, "goal.pt")  # no encoder to copy: the new one starts fresh


def test_a_vision_run_warm_starts_from_one_of_its_own_strides(tmp_path, f32):
    Trainer(tmp_path / "src", PPO, VISION, progress=False).train(until_iteration=1)
    Trainer(tmp_path / "dst", PPO, VISION, progress=False,
            warm_start=WarmStart(init_from=str(tmp_path / "src")))
    with pytest.raises(ValueError, match="conv strides"):
        Trainer(tmp_path / "fast", PPO, VISION, NetworkConfig(conv_strides=FAST_CONV_STRIDES), progress=False,
                warm_start=WarmStart(init_from=str(tmp_path / "src")))


def test_the_learning_check_tool_trains_each_setting_from_the_goal_policy(f32):
    """tools/encoder_learning_check.py at a tiny size: the run builds the strides it names."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "encoder_learning_check.py"
    spec = importlib.util.spec_from_file_location("encoder_learning_check", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    row = tool.one_run((4, 2, 1), seed=3, iterations=1, tail=1, num_envs=2, num_steps=4)
    assert row["conv_strides"] == [4, 2, 1] and row["iterations"] == 1 and row["global_step"] == 8
    assert set(row) >= {"episodic_return", "success_rate", "collision_rate", "sps"}
