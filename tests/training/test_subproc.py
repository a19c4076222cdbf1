"""The parameter-sharing vector env split over two processes equals the in-process one."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from platoon_env.envs import CarFollowerVecEnv, CarPlatoonConfig  # noqa: E402
from platoon_env.training.subproc import SubprocFollowerVecEnv  # noqa: E402


def test_two_processes_equal_one():
    cfg = CarPlatoonConfig(n_followers=3, episode_length_s=1.0)
    multi = SubprocFollowerVecEnv("car", 4, 2, cfg, seed=3)
    try:
        one = CarFollowerVecEnv(4, config=cfg, seed=3)
        np.testing.assert_array_equal(multi.reset(), one.reset())
        acts = np.random.default_rng(0).uniform(-1, 1, (12, 12, 1)).astype(np.float32)
        for a in acts:
            (o1, r1, d1, i1), (o2, r2, d2, i2) = multi.step(a), one.step(a)
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(r1, r2)
            np.testing.assert_array_equal(d1, d2)
            assert [i["platoon"] for i in i1] == [i["platoon"] for i in i2]
            for x, y in zip(i1, i2, strict=True):
                assert ("terminal_observation" in x) == ("terminal_observation" in y)
                if "terminal_observation" in x:
                    np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
        assert multi.seed(5) == one.seed(5)
        np.testing.assert_array_equal(multi.reset(), one.reset())
        assert multi.get_attr("n_followers", indices=[0, 11]) == [3, 3]
    finally:
        multi.close()
