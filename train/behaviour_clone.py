"""Start a PPO run from a behaviour-cloned PD law with the predecessor's acceleration fed forward.

    .venv/bin/python train/behaviour_clone.py CONFIG.toml --out DIR [--steps N] [--epochs E]
                                              [--kp KP] [--kv KV] [--kpl KPL] [--kvl KVL]
                                              [--seed S]
    platoon train CONFIG.toml --resume DIR --out RUN

The first command rolls the teacher ``a = a_pred + kp e + kv de/dt`` out for N agent steps in the
config's training env (absolute action mode), fits a new policy's mean action to it and its value
function to the rollouts' returns (``platoon_env.training.imitation``), and saves the model with
its VecNormalize statistics in DIR; the second fine-tunes it with PPO. ``--kpl``, ``--kvl`` add
``kpl e_L + kvl de_L/dt`` on the leader's received position error and speed difference where a
follower reads the leader beyond its predecessor (PLF from the second follower on).
"""

from __future__ import annotations

import argparse
import json


def main(argv: list[str] | None = None) -> int:
    from platoon_env.training import config as tc
    from platoon_env.training.imitation import clone_pd_feedforward

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config")
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=200_000, help="agent steps of teacher rollouts")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--kp", type=float, default=0.2, help="spacing-error gain [1/s^2]")
    ap.add_argument("--kv", type=float, default=0.7, help="gap-rate gain [1/s]")
    ap.add_argument("--kpl", type=float, default=0.0, help="leader position-error gain [1/s^2] (PLF)")
    ap.add_argument("--kvl", type=float, default=0.0, help="leader speed-difference gain [1/s] (PLF)")
    ap.add_argument("--seed", type=int, default=None, help="seed (overrides the config's)")
    a = ap.parse_args(argv)
    cfg = tc.load(a.config, None if a.seed is None else {"seed": a.seed})
    log = clone_pd_feedforward(cfg, a.out, a.steps, a.epochs, a.kp, a.kv, a.kpl, a.kvl)
    print(json.dumps(log))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
