"""``platoon evaluate``: rows equal a direct rollout, aggregates are rliable's IQM, CLI errors name the option."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from agents import ACCPolicy, AdaptiveLawPolicy
from platoon_env.cli import main
from platoon_env.scenarios import HELD_OUT_SEEDS, get_suite
from platoon_env.scenarios.evaluate import ROW_METRICS, aggregate, evaluate, parse_policy_args

EPISODE_S = 3.0
ROAD = str(Path(__file__).resolve().parents[2] / "platoon_env" / "route" / "data" / "default_road.json")


def _direct(scenario, policy_cls, seed, **overrides):
    """Roll the scenario out by hand and compute the metrics with plain numpy."""
    env = scenario.make_env(episode_length_s=EPISODE_S, record_interval_s=0.01, **overrides)
    policy = policy_cls(env)
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    err, gap, power, acc, coll = [], [], [], [], False
    while env.agents:
        obs, _, term, _, infos = env.step(policy.act(obs))
        ag = env.possible_agents
        err.append([infos[a]["spacing_error_m"] for a in ag])
        gap.append([infos[a]["gap_m"] for a in ag])
        power.append([infos[a]["traction_power_w"] for a in ag])
        acc.append([infos[a]["accel_mps2"] for a in ag])
        coll = coll or any(infos[a]["collision"] for a in ag)
    err, gap, power, acc = (np.array(x) for x in (err, gap, power, acc))
    dt = env.config.control_period_s
    jerk = np.gradient(acc, dt, axis=0)
    return {
        "spacing_rms_m": np.sqrt(np.mean(err**2)),
        "spacing_max_m": np.abs(err).max(),
        "min_gap_m": gap.min(),
        "collision": coll,
        "jerk_rms_mps3": np.sqrt(np.mean(jerk**2)),
        "energy_j": np.trapezoid(power, dx=dt, axis=0).sum(),
        "steps": err.shape[0],
    }


def test_two_baselines_on_two_scenarios_give_the_rows_of_a_direct_rollout():
    scenarios = [get_suite("car-v2v").scenarios("held-out")[0], get_suite("car-mismatch").scenarios("held-out")[3]]
    rows, skipped = evaluate(scenarios, parse_policy_args(["adaptive", "acc"]), 2, episode_length_s=EPISODE_S)
    assert not skipped
    assert len(rows) == 2 * 2 * 2
    assert [(r["scenario"], r["policy"], r["seed"]) for r in rows] == [
        (sc.name, p, s) for sc in scenarios for p in ("adaptive", "acc") for s in HELD_OUT_SEEDS[:2]
    ]
    for r in rows:
        assert set(ROW_METRICS) <= set(r)
        sc = next(s for s in scenarios if s.name == r["scenario"])
        want = _direct(sc, {"adaptive": AdaptiveLawPolicy, "acc": ACCPolicy}[r["policy"]], r["seed"])
        for k, v in want.items():
            assert r[k] == pytest.approx(v, rel=1e-9, abs=1e-12), (r["scenario"], r["policy"], k)
        assert r["iso2631_wk_rms_mps2"] > 0 and r["max_overspeed_mps"] >= 0
    # different seeds are different episodes
    assert rows[0]["spacing_rms_m"] != rows[1]["spacing_rms_m"]


def test_the_dynamics_step_option_reaches_every_env():
    sc = get_suite("car-v2v").scenarios("held-out")[1]
    rows, _ = evaluate([sc], parse_policy_args(["adaptive"]), 1, episode_length_s=EPISODE_S, dt_s=2e-4)
    want = _direct(sc, AdaptiveLawPolicy, HELD_OUT_SEEDS[0], dt_s=2e-4)
    default = _direct(sc, AdaptiveLawPolicy, HELD_OUT_SEEDS[0])
    assert rows[0]["spacing_rms_m"] == pytest.approx(want["spacing_rms_m"], rel=1e-9)
    assert rows[0]["spacing_rms_m"] != pytest.approx(default["spacing_rms_m"], rel=1e-9)


def _fake_rows(values):
    """Rows of one suite and policy: values[scenario][episode] as spacing_rms_m."""
    rows = []
    for k, col in enumerate(values):
        for e, v in enumerate(col):
            rows.append(
                {
                    "suite": "s",
                    "scenario": f"s/{k}",
                    "policy": "p",
                    "policy_instance": 0,
                    "seed": e,
                    **{m: float(v) for m in ROW_METRICS},
                    "collision": e == 0,
                    "min_ttc_s": None,
                    "numerical_failure": False,
                }
            )
    return rows


def test_aggregates_are_the_interquartile_mean_with_a_bootstrap_interval():
    from rliable.metrics import aggregate_iqm
    from scipy.stats import trim_mean

    from platoon_env.scenarios.evaluate import _iqm_rows

    rng = np.random.default_rng(3)
    values = rng.lognormal(size=(3, 8))
    values[0, 0] = 1e3  # an outlier the IQM ignores
    (agg,) = aggregate(_fake_rows(values), reps=500)
    assert agg["spacing_rms_m_iqm"] == pytest.approx(trim_mean(values.ravel(), 0.25))
    assert agg["spacing_rms_m_iqm"] == pytest.approx(aggregate_iqm(values.T))
    for n in (5, 8, 9, 11):  # the vectorised IQM is rliable's for any count
        x = rng.normal(size=(2, n))
        np.testing.assert_allclose(_iqm_rows(x), [aggregate_iqm(x[0]), aggregate_iqm(x[1])], rtol=1e-12)
    lo, hi = agg["spacing_rms_m_ci95"]
    assert lo < agg["spacing_rms_m_iqm"] < hi < values.max()
    assert agg["collision_rate"] == pytest.approx(1 / 8)
    assert agg["episodes"] == 24 and agg["scenarios"] == 3 and agg["min_ttc_s_worst"] is None


def _cli_error(capsys, argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, option",
    [
        (["--suite", "car-foo", "--policy", "adaptive"], "--suite"),
        (["--policy", "adaptive"], "--suite"),
        (["--suite", "car-nominal"], "--policy"),
        (["--suite", "car-nominal", "--policy", "adaptve"], "--policy"),
        (["--suite", "car-nominal", "--policy", "pretrained:nonesuch"], "--policy"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--episodes", "0"], "--episodes"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--episodes", "two"], "--episodes"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--episodes", "21"], "--episodes"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--split", "test"], "--split"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--route", "no/such/route.json"], "--route"),
        (["--suite", "train-nominal", "--policy", "adaptive", "--route", "ROAD"], "--route"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--episode-length", "-1"], "--episode-length"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--dt", "0.01"], "--dt"),
        (["--suite", "car-nominal", "--policy", "adaptive", "--dt", "fast"], "--dt"),
    ],
)
def test_cli_errors_name_the_option(capsys, argv, option):
    argv = [ROAD if a == "ROAD" else a for a in argv]
    err = _cli_error(capsys, ["evaluate", *argv])
    assert "error: argument " + option in err, err
    assert err.splitlines()[-1].startswith(("platoon: error:", "platoon evaluate: error:"))


def test_cli_writes_results_table_and_plots(tmp_path, capsys):
    out = tmp_path / "ev"
    assert (
        main(
            [
                "evaluate",
                "--suite",
                "car-errors",
                "--route",
                ROAD,
                "--policy",
                "adaptive",
                "--policy",
                "lazy=random",
                "--episodes",
                "1",
                "--episode-length",
                "1",
                "--out",
                str(out),
                "--quiet",
                "--bootstrap-reps",
                "200",
            ]
        )
        == 0
    )
    rows = json.loads((out / "results.json").read_text())
    # --route: the suite's two conditions once each on that route (not once per held-out route)
    assert sorted({r["scenario"] for r in rows}) == [
        "car-errors/held-out/err1@default_road",
        "car-errors/held-out/err3@default_road",
    ]
    assert {r["policy"] for r in rows} == {"adaptive", "lazy"} and len(rows) == 4
    with open(out / "results.csv") as f:
        assert set(ROW_METRICS) <= set(next(csv.reader(f)))
    md = (out / "results.md").read_text()
    assert "| car-errors | adaptive | 2 |" in md
    assert (out / "fig_car-errors.png").stat().st_size > 1000
    assert "pretrained policies:" in (main(["evaluate", "--list"]) == 0 and capsys.readouterr().out)


def test_a_policy_that_needs_env_settings_gets_an_env_with_them(monkeypatch):
    import agents.resolve

    seen = []

    class NeedsSettings(AdaptiveLawPolicy):
        env_overrides = {"w_jerk": 0.5}

        def __init__(self, env):
            super().__init__(env)
            seen.append(env.config)

    monkeypatch.setattr(agents.resolve, "make_policy", lambda spec, env: NeedsSettings(env))
    sc = get_suite("car-v2v").scenarios("held-out")[2]
    rows, _ = evaluate([sc], parse_policy_args(["model"]), 1, episode_length_s=0.5)
    assert [c.w_jerk for c in seen] == [0.02, 0.5]
    assert seen[-1].delay_s == sc.config["delay_s"] and len(rows) == 1


def test_a_trained_model_path_is_evaluated_like_a_baseline(tmp_path):
    """``platoon train`` (a tiny residual PPO) then ``platoon evaluate --policy LABEL=RUN_DIR``."""
    pytest.importorskip("stable_baselines3")
    from platoon_env.training import train_from_file

    cfg = tmp_path / "tiny.toml"
    run = tmp_path / "run"
    cfg.write_text(f"""
family = "car"
algorithm = "PPO"
seed = 1
total_timesteps = 300
n_platoons = 1
out = "{run.as_posix()}"
progress_bar = false
[env]
n_followers = 3
episode_length_s = 1.0
action_mode = "residual"
[algo]
n_steps = 50
batch_size = 50
n_epochs = 1
[algo.policy_kwargs]
net_arch = [4]
""")
    train_from_file(cfg, quiet=True)
    out = tmp_path / "ev"
    assert (
        main(
            [
                "evaluate",
                "--suite",
                "car-v2v",
                "--policy",
                f"tiny={run}",
                "--policy",
                "adaptive",
                "--episodes",
                "1",
                "--episode-length",
                "1",
                "--out",
                str(out),
                "--quiet",
                "--bootstrap-reps",
                "200",
                "--no-figures",
            ]
        )
        == 0
    )
    rows = json.loads((out / "results.json").read_text())
    tiny = [r for r in rows if r["policy"] == "tiny"]
    assert len(tiny) == 6 and all(np.isfinite(r["spacing_rms_m"]) for r in tiny)
    law = {r["scenario"]: r for r in rows if r["policy"] == "adaptive"}
    # a residual policy (a correction of at most 1 m/s^2 on the law) stays near the law over 1 s
    assert all(abs(r["spacing_max_m"] - law[r["scenario"]]["spacing_max_m"]) < 1.0 for r in tiny)


def test_a_scenario_that_cannot_be_shortened_is_listed_as_not_run():
    late = [sc for sc in get_suite("car-emergency").scenarios("validation") if "40" in sc.condition][:1]
    assert late, [sc.condition for sc in get_suite("car-emergency").scenarios("validation")]
    rows, skipped = evaluate(late, parse_policy_args(["adaptive"]), 1, episode_length_s=30.0)
    assert rows == [] and len(skipped) == 1
    assert "leader_emergency_brake_s" in skipped[0]["reason"]


def test_cli_training_step_fits_each_scenarios_masses(tmp_path, capsys):
    # train-mismatch draws carbodies down to 0.8x: "training" must become a step within their
    # coupler bound there (a fixed 0.625 ms would be refused), every condition runs
    out = tmp_path / "ev"
    argv = ["evaluate", "--suite", "train-mismatch", "--policy", "adaptive", "--episodes", "1"]
    argv += ["--episode-length", "0.2", "--dt", "training", "--out", str(out), "--quiet", "--no-figures"]
    assert main(argv + ["--bootstrap-reps", "200"]) == 0
    capsys.readouterr()
    rows = json.loads((out / "results.json").read_text())
    assert {r["scenario"].split("/")[2].split("@")[0] for r in rows} == {"light", "heavy", "wet", "heavy-wet"}


def test_cli_a_file_that_is_no_model_is_named_before_any_rollout(tmp_path, capsys):
    bad = tmp_path / "model.zip"
    bad.write_text("not a zip archive")
    err = _cli_error(capsys, ["evaluate", "--suite", "car-nominal", "--policy", str(bad)])
    assert "error: argument --policy: checkpoint" in err and "is not a Stable-Baselines3 model" in err
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    err = _cli_error(capsys, ["evaluate", "--suite", "car-nominal", "--policy", str(run_dir)])
    assert "error: argument --policy: checkpoint" in err and "does not exist" in err
    # a zip archive that is no SB3 model: load_trained_policy names it (listed as not run)
    import zipfile

    from agents.trained import load_trained_policy
    from platoon_env import car_platoon_v0
    from platoon_env._validation import ParameterError

    fake = tmp_path / "fake.zip"
    with zipfile.ZipFile(fake, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(ParameterError, match="is not a loadable PPO model"):
        load_trained_policy(fake, car_platoon_v0.parallel_env())
