"""diesel-ros compare: fronts and hypervolumes, option errors, and local = Dask results."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from diesel_ros.cli import main
from diesel_ros.system.compare_jobs import overshoot
from diesel_ros.system.compare_report import format_table, fronts, hypervolume

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "default"


def test_hypervolume_of_known_fronts() -> None:
    assert hypervolume([(1.0, 1.0)], (2.0, 3.0)) == pytest.approx(2.0)
    # two points: the union of their boxes, a dominated third point adds nothing
    two = hypervolume([(0.0, 2.0), (1.0, 1.0)], (2.0, 3.0))
    assert two == pytest.approx(2.0 * 1.0 + 1.0 * 1.0)
    assert hypervolume([(0.0, 2.0), (1.0, 1.0), (1.5, 2.5)], (2.0, 3.0)) == pytest.approx(two)
    assert hypervolume([(3.0, 0.0)], (2.0, 3.0)) == 0.0  # outside the box


def _run(ctrl: str, value: float, seed: int, profile: str, rmse: float, excess: float) -> dict:
    return {"plant": "neural", "controller": ctrl, "knob": "k", "value": value, "seed": seed,
            "profile": profile, "speed_rmse_transient": rmse, "opacity_excess": excess,
            "opacity_peak": 1.0, "speed_rmse": rmse / 2}


def test_fronts_are_medians_over_seeds_and_profiles_with_min_max() -> None:
    runs = [_run("a", 0.0, s, p, 10.0 * (s + 1) + (p == "y"), 5.0 - s)
            for s in range(3) for p in ("x", "y")]
    runs += [_run("b", 1.0, 0, "x", 100.0, 0.5)]
    f = fronts(runs)["neural"]
    point = f["controllers"]["a"]["points"][0]
    assert point["runs"] == 6 and point["value"] == 0.0
    assert point["speed_rmse_transient"] == {"median": 20.5, "min": 10.0, "max": 31.0}
    assert point["opacity_excess"]["median"] == 4.0
    ref = f["reference_point"]
    assert ref["speed_rmse_transient"] == pytest.approx(110.0)
    assert ref["opacity_excess"] == pytest.approx(4.4)
    assert f["controllers"]["b"]["hypervolume_classical_box"] == pytest.approx(
        (4.4 - 0.5) * (110.0 - 100.0))
    assert "hypervolume" in format_table({"fronts": {"neural": f}, "nmpc": {}})


def test_overshoot_ignores_the_fall_after_a_step_down() -> None:
    import numpy as np

    ref = np.array([1000.0] * 5 + [1500.0] * 40 + [1000.0] * 40)
    speed = ref.copy()
    speed[10] += 12.0  # overshoot after the rise
    speed[50] += 300.0  # still above the reference after the step down: not overshoot
    assert overshoot(speed, ref) == pytest.approx(12.0)


@pytest.mark.parametrize(("argv", "match"), [
    (["--workers", "0"], "--workers must be"),
    (["--seeds", "0"], "--seeds must be"),
    (["--scheduler", "localhost:8786"], "--scheduler must look like"),
    (["--profile-dir", "/nonexistent"], "--profile-dir"),
    (["--opacity-smoothing", "1"], "--opacity-smoothing must be below 1"),
    (["--opacity-smoothing", "-0.1"], "--opacity-smoothing must be"),
    (["--opacity-smoothing", "nan"], "--opacity-smoothing must be"),
    (["--recurrent-cap", "-1"], "--recurrent-cap must be"),
    (["--recurrent-cap", "inf"], "--recurrent-cap must be"),
])
def test_bad_options_are_one_line_errors(tmp_path, capsys, argv, match) -> None:
    code = main(["compare", "--model", str(MODEL), "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and match in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_directory_without_a_model_is_refused(tmp_path, capsys) -> None:
    assert main(["compare", "--model", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no model.json" in capsys.readouterr().err


def _short_profiles(root: Path) -> Path:
    """Profiles of a few seconds each under the names --quick uses."""
    root.mkdir()
    step = "initial_speed: {0}\nsegments:\n  - {{hold: 0.5}}\n  - {{step: {1}, hold: 2.5}}\n"
    (root / "fig11.yaml").write_text(step.format(1000, 1500))
    (root / "training.yaml").write_text(step.format(1100, 1700))
    return root


def _compare(tmp_path: Path, out: str, *extra: str) -> dict:
    profiles = tmp_path / "profiles"
    if not profiles.exists():
        _short_profiles(profiles)
    argv = ["compare", "--model", str(MODEL), "--out", str(tmp_path / out), "--quick",
            "--plants", "neural", "--profile-dir", str(profiles),
            "--pretrain-cache", str(tmp_path / "pretraining"), *extra]
    assert main(argv) == 0
    return json.loads((tmp_path / out / "compare.json").read_text())


def _comparable(result: dict) -> list:
    drop = {"wall_s"}
    return sorted(tuple(sorted((k, json.dumps(v)) for k, v in r.items() if k not in drop))
                   for r in result["runs"])


def test_a_dask_cluster_gives_the_local_results(tmp_path, monkeypatch, capsys) -> None:
    distributed = pytest.importorskip("distributed")
    local = _compare(tmp_path, "local", "--workers", "1", "--pretrain")
    out = capsys.readouterr()
    assert out.err.count("[run ") == 6 and "hypervolume" in out.out  # a line per run
    runs = local["runs"]
    assert {r["controller"] for r in runs} == {"neural", "baseline", "nmpc"}
    assert all(r["train_profile"] == "training" != r["profile"]
               for r in runs if r["controller"] == "neural")
    assert (tmp_path / "local" / "fronts_neural.png").stat().st_size > 1000
    assert local["nmpc"]["solve_ms_p99"] > 0 and local["nmpc"]["horizon"] == 10
    # the bulk ran through the core; one job per controller again through the nodes,
    # with a bag, and the figures agree
    assert {r["route"] for r in runs} == {"core"} and local["route"] == "core"
    assert local["law"] == "robust"  # NN_U's default learning law and opacity smoothing
    assert local["opacity_smoothing"] == 0.65 and local["recurrent_cap"] == 3.0
    # NN_U pre-trained by DAgger on the NMPC (--pretrain), one data set per eta_Op
    assert local["pretrained"] and [p["eta_op"] for p in local["pretraining"]] == [0.0, 1.0]
    assert all(r["pretrained"] for r in runs if r["controller"] == "neural")
    assert len(list((tmp_path / "pretraining").glob("imitation_*.npz"))) == 2
    checks = local["cross_check"]
    assert {c["controller"] for c in checks} == {"neural", "baseline", "nmpc"}
    for c in checks:
        assert c["equal"] and max(c["max_abs_diff"].values()) <= 1e-9, c
    bags = list((tmp_path / "local" / "cross_check").glob("*/*/*/bag"))
    assert len(bags) == 3 and all(b.is_dir() for b in bags)
    assert "cross-check" in out.out

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH",
                                                                                 "")]))
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=1,
                                  processes=True, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = _compare(tmp_path, "dask", "--scheduler", cluster.scheduler_address,
                          "--pretrain")
    assert _comparable(remote) == _comparable(local)
    assert remote["baseline_tuning"]["kp"] == local["baseline_tuning"]["kp"]


def test_cross_check_reports_the_largest_difference() -> None:
    from diesel_ros.system.compare_jobs import CHECKED, cross_check

    core = [{**_run("a", 1.0, 0, p, 50.0, 2.0), "overshoot": 1.0} for p in ("x", "y")]
    same = cross_check(core, [dict(r) for r in core])
    assert same["equal"] and all(same["max_abs_diff"][k] == 0.0 for k in CHECKED)
    moved = [dict(r) for r in core]
    moved[1]["opacity_excess"] += 1e-6
    diff = cross_check(core, moved)
    assert not diff["equal"] and diff["max_abs_diff"]["opacity_excess"] == pytest.approx(1e-6)
    with pytest.raises(ValueError):
        cross_check(core, core[:1])


def test_law_option_reaches_only_the_neural_jobs(tmp_path) -> None:
    """--law paper and --opacity-smoothing set NN_U's parameters on its jobs only; the
    baseline and NMPC get nothing."""
    from diesel_ros.system.compare import CompareConfig, _base_job, _jobs, cross_check_jobs

    cfg = CompareConfig.quick(MODEL, tmp_path, law="paper", pretrain=True,
                              opacity_smoothing=0.0, recurrent_cap=0.0)
    jobs = _jobs(cfg, _base_job(cfg), (1.5e-3, 0.4))
    assert {j.controller for j in jobs} == {"neural", "baseline", "nmpc"}
    pre = {"network.inputs": "extended", "network.hidden": 20}
    for j in jobs:
        assert j.route == "core"
        assert j.extra == ({"learning.law": "paper", "network.opacity_smoothing": 0.0,
                            "learning.recurrent_cap": 0.0, **pre}
                           if j.controller == "neural" else {})
        assert j.pretrain == (j.controller == "neural")
    # the default: the paper's NN_U, eq. (23)'s five inputs, no pre-training
    cfg = CompareConfig.quick(MODEL, tmp_path)
    for j in _jobs(cfg, _base_job(cfg), (1.5e-3, 0.4)):
        assert j.extra == {} and not j.pretrain
    checks = cross_check_jobs(jobs, tmp_path / "cc")
    assert len(checks) == 6 and {j.route for j in checks} == {"nodes"}


@pytest.mark.parametrize("bad", [{"opacity_smoothing": 1.0}, {"recurrent_cap": -1.0},
                                 {"law": "fast"}])
def test_compare_config_refuses_bad_nn_u_options_when_built(tmp_path, bad) -> None:
    """A programmatic caller hears of a bad NN_U option at once, not from a worker."""
    from diesel_ros.control import ControlConfigError
    from diesel_ros.system.compare import CompareConfig

    with pytest.raises(ControlConfigError):
        CompareConfig.quick(MODEL, tmp_path, **bad)


def test_core_route_runs_the_nmpc_settings_a_job_carries() -> None:
    """``job.extra`` reaches the core's NMPC as it reaches the node's parameters."""
    from diesel_ros.system.compare_jobs import Job, nmpc_config

    job = Job(plant="physics", controller="nmpc", value=3.0, seed=0, model="m", out="o",
              evaluate=(), train=("training", "t.yaml"), extra={"solver": "ipopt"})
    cfg = nmpc_config(job, 0.25, {**job.extra, "max_solve_time": 0.1})
    assert (cfg.solver, cfg.opacity_weight, cfg.init_command) == ("ipopt", 3.0, 0.25)
    assert cfg.max_solve_time is None  # offline: no wall-clock budget, whatever was asked
    with pytest.raises(ValueError, match="horizn"):
        nmpc_config(job, 0.25, {"horizn": 12})


def _neural_job(tmp_path: Path, adapt: bool, evaluate: tuple[str, ...], route: str = "core",
                starts: int = 1):
    from diesel_ros.system.compare_jobs import Job

    profiles = tmp_path / "profiles"
    if not profiles.exists():
        _short_profiles(profiles)
        step = "initial_speed: {0}\nsegments:\n  - {{hold: 0.5}}\n  - {{step: {1}, hold: 2.5}}\n"
        (profiles / "down.yaml").write_text(step.format(1600, 1100))
        (profiles / "validation.yaml").write_text(step.format(1300, 1800))
    out = tmp_path / f"{route}_{int(adapt)}_{starts}_{'_'.join(evaluate)}"
    return Job(plant="physics", controller="neural", value=3.0, seed=0, model=str(MODEL),
               out=str(out), evaluate=tuple((n, str(profiles / f"{n}.yaml")) for n in evaluate),
               train=("training", str(profiles / "training.yaml")), delay=4, noise=False,
               passes=(1, 1, 0.02), route=route, adapt=adapt, starts=starts,
               validation=("validation", str(profiles / "validation.yaml")))


def test_adapt_keeps_nn_u_learning_on_each_profile_afresh(tmp_path) -> None:
    """By default NN_U learns while evaluated, every profile from the trained weights."""
    from diesel_ros.system.compare_jobs import run_job

    frozen = run_job(_neural_job(tmp_path, False, ("fig11", "down")))  # --frozen
    adapting = run_job(_neural_job(tmp_path, True, ("fig11", "down")))
    assert [r["adapting"] for r in frozen + adapting] == [False, False, True, True]
    for a, b in zip(frozen, adapting, strict=True):
        assert a["speed_rmse"] != b["speed_rmse"]  # it did learn
        assert a["training_criterion"] == b["training_criterion"]  # the same training
    # "down" after "fig11" is "down" alone: no profile starts from what another taught
    alone = run_job(_neural_job(tmp_path, True, ("down",)))
    assert alone[0]["speed_rmse"] == adapting[1]["speed_rmse"]
    assert alone[0]["opacity_excess"] == adapting[1]["opacity_excess"]


def test_adapt_runs_the_same_through_the_nodes(tmp_path, ros_env) -> None:
    """The core's adapting evaluation is the controller node's, to the cross-check's 1e-9."""
    from diesel_ros.system.compare_jobs import cross_check, run_job

    core = run_job(_neural_job(tmp_path, True, ("fig11",)))
    nodes = run_job(_neural_job(tmp_path, True, ("fig11",), route="nodes"))
    assert cross_check(core, nodes)["equal"], cross_check(core, nodes)


@pytest.mark.parametrize("adapt", [True, False])
def test_starts_keep_the_one_that_tracks_speed_best_on_validation(tmp_path, adapt) -> None:
    """Several starts: each is validated, the lowest validation speed RMSE is kept, and
    the evaluation is that start's own job (its network seed, one start) bit for bit."""
    from dataclasses import replace

    from diesel_ros.system.compare_jobs import run_job, start_seed

    job = _neural_job(tmp_path, adapt, ("fig11", "down"), starts=3)
    records = run_job(job)
    starts = records[0]["training_starts"]
    assert [s["network_seed"] for s in starts] == [start_seed(0, j) for j in range(3)]
    rmse = [s["validation_speed_rmse"] for s in starts]
    assert len(set(rmse)) == 3  # three different networks
    kept = records[0]["start_kept"]
    assert kept == rmse.index(min(rmse))
    assert records[0]["training_criterion"] == starts[kept]["training_criterion"]
    alone = run_job(replace(job, out=str(tmp_path / "alone"), starts=1,
                            extra={"network.seed": start_seed(0, kept)}))
    for a, b in zip(records, alone, strict=True):
        assert (a["speed_rmse"], a["opacity_excess"]) == (b["speed_rmse"], b["opacity_excess"])
    assert alone[0]["training_starts"][0]["validation_speed_rmse"] is None


def test_starts_need_a_validation_profile(tmp_path) -> None:
    from dataclasses import replace

    from diesel_ros.system.compare_jobs import run_job

    job = replace(_neural_job(tmp_path, True, ("fig11",), starts=2), validation=None)
    with pytest.raises(ValueError, match="validation profile"):
        run_job(job)


def test_starts_run_the_same_through_the_nodes(tmp_path, ros_env) -> None:
    """The nodes route validates and keeps the same start as the core, to 1e-9."""
    from diesel_ros.system.compare_jobs import cross_check, run_job

    core = run_job(_neural_job(tmp_path, True, ("fig11",), starts=2))
    nodes = run_job(_neural_job(tmp_path, True, ("fig11",), route="nodes", starts=2))
    assert core[0]["start_kept"] == nodes[0]["start_kept"]
    assert [s["validation_speed_rmse"] for s in core[0]["training_starts"]] == pytest.approx(
        [s["validation_speed_rmse"] for s in nodes[0]["training_starts"]], abs=1e-9)
    assert cross_check(core, nodes)["equal"], cross_check(core, nodes)
