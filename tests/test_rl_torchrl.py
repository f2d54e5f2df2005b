"""TorchRL's PettingZoo wrapper runs the envs unmodified."""

from __future__ import annotations

import warnings

import pytest

from hjgames_env import ENVS

pytest.importorskip("torchrl", reason="torchrl is not installed beside this torch (the dev extra installs it)")


@pytest.mark.parametrize("name", sorted(ENVS))
@pytest.mark.parametrize("normalize", [False, True])
def test_torchrl_pettingzoo_wrapper_passes_check_env_specs_and_rolls_out(name, normalize):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        warnings.filterwarnings("error", message=".*not writable")  # infos hand out writable arrays
        env = PettingZooWrapper(ENVS[name].parallel_env(normalize=normalize), use_mask=False)
        check_env_specs(env, seed=0)
        rollout = env.rollout(10)
    assert rollout.batch_size == (10,)
    info = rollout["player", "info"]
    assert set(info.keys()) >= {"collision", "running_cost", "state", "action", "time_to_go"}
    assert rollout["next", "player", "observation"].shape[-1] == env.observation_spec["player", "observation"].shape[-1]
