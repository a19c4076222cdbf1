"""Thin wrapper of ``platoon train`` kept for old command lines: trains the shipped car PPO
recipe (``train/configs/car_ppo_residual.toml``: parameter sharing over all followers, residual
mode on the adaptive law, VecNormalize) or the config given.

    .venv/bin/python train/train_ppo.py [CONFIG.toml] [--out DIR] [--seed N] [--total-timesteps N]
                                        [--resume CHECKPOINT] [--quiet]

is exactly ``platoon train CONFIG.toml ...`` (see ``train/README.md``). The old flags
(``--env-id``, ``--n-envs``) are gone: the one-central-controller layout they trained is not the
parameter sharing the platoon envs are designed for.
"""

from __future__ import annotations

import sys
from pathlib import Path

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "car_ppo_residual.toml"


def main(argv: list[str] | None = None) -> int:
    from platoon_env.cli import main as cli_main

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        argv.insert(0, str(DEFAULT_CONFIG))
    return cli_main(["train", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
