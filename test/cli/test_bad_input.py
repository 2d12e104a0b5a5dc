"""Bad command-line input: one ``error: ...`` line, exit 2, and nothing left on disk."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from diesel_ros.cli import main
from diesel_ros.cli._run import CommandError, check_number, output_directory

PROFILE = """sample_time: 0.1
initial_speed: 1000
segments:
  - {hold: 1}
  - {step: 1300, hold: 1}
"""


def _error(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in errors[0], errors[0]
    return errors[0]


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


@pytest.mark.parametrize(("extra", "needle"), [
    (["--seed", "-1"], "--seed"),
    (["--low", "-1", "--high", "2"], "--low"),
    (["--low", "0.2", "--high", "2"], "--high"),
    (["--duration", "inf"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "-3"], "--duration"),
    (["--low", "0.9", "--high", "0.1"], "must be below --high"),
    (["--min-hold", "5", "--max-hold", "1"], "--min-hold"),
    (["--max-hold", "4000"], "--max-hold"),
])
def test_record_rejects_bad_options_before_creating_anything(
        tmp_path: Path, capsys, extra: list[str], needle: str) -> None:
    argv = ["record", "--out", str(tmp_path / "bag"), "--duration", "2", *extra]
    _error(capsys, argv, needle)
    assert _leftovers(tmp_path) == []


def test_record_into_an_unwritable_place_says_why(tmp_path: Path, capsys) -> None:
    _error(capsys, ["record", "--out", "/proc/diesel_ros_bag", "--duration", "1"],
           "cannot write --out /proc/diesel_ros_bag")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_record_into_a_read_only_directory_says_why(tmp_path: Path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    _error(capsys, ["record", "--out", str(ro / "bag"), "--duration", "1"], "Permission denied")


def test_a_failing_run_keeps_what_it_recorded_and_force_replaces(tmp_path: Path, capsys,
                                                                monkeypatch) -> None:
    """A recording is written in place: a failure before any data leaves nothing, a
    failure after some keeps it at the named path (as a SIGKILL would), refused again
    unless --force."""
    import diesel_ros.system.record as system_record
    from diesel_ros.nodes.parameters import ParameterError

    def fails_at_start(out: Path, *_args: object, **_kw: object) -> None:
        assert out.is_dir() and not any(out.iterdir())  # the named path, from the start
        raise ParameterError("a node refused its parameters")

    def fails_half_way(out: Path, *_args: object, **_kw: object) -> None:
        (out / "bag_0.mcap").write_bytes(b"half")
        raise ParameterError("a node failed half way")

    with monkeypatch.context() as patch:
        patch.setattr(system_record, "record", fails_at_start)
        _error(capsys, ["record", "--out", str(tmp_path / "bag"), "--duration", "2"],
               "refused")
        assert _leftovers(tmp_path) == []
        patch.setattr(system_record, "record", fails_half_way)
        _error(capsys, ["record", "--out", str(tmp_path / "bag"), "--duration", "2"],
               "half way")
        assert _leftovers(tmp_path) == ["bag"]
        assert (tmp_path / "bag" / "bag_0.mcap").read_bytes() == b"half"
    bag = tmp_path / "bag"
    _error(capsys, ["record", "--out", str(bag), "--duration", "1"], "exists", "--force")
    assert main(["record", "--out", str(bag), "--duration", "1", "--force"]) == 0
    first = (bag / "metadata.yaml").read_text()
    _error(capsys, ["record", "--out", str(bag), "--duration", "2"], "exists", "--force")
    assert main(["record", "--out", str(bag), "--duration", "2", "--force"]) == 0
    assert (bag / "metadata.yaml").read_text() != first
    assert _leftovers(tmp_path) == ["bag"] and (bag / "bag_0.mcap").is_file()


@pytest.mark.parametrize(("extra", "needle"), [
    (["--eta-op", "-1"], "--eta-op"), (["--eta-op", "nan"], "--eta-op"),
    (["--passes", "0"], "--passes"), (["--passes", "-2"], "--passes"),
])
def test_loop_rejects_bad_options(capsys, extra: list[str], needle: str) -> None:
    _error(capsys, ["loop", "--controller", "baseline", *extra], needle)


def test_loop_bag_rule_and_metric_units(tmp_path: Path, capsys) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text(PROFILE)
    bag = tmp_path / "bag"
    bag.mkdir()
    _error(capsys, ["loop", "--controller", "baseline", "--profile", str(profile),
                    "--bag", str(bag)], "--bag", "exists")
    assert _leftovers(bag) == []
    assert main(["loop", "--controller", "baseline", "--profile", str(profile),
                 "--bag", str(bag), "--force"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["units"]["speed_rmse"] == "rpm" and out["units"]["opacity_peak"] == "%"
    assert (bag / "bag_0.mcap").is_file() and _leftovers(tmp_path) == ["bag", "p.yaml"]


def test_check_number_and_output_directory_helpers(tmp_path: Path) -> None:
    assert check_number("--x", 0.5, lo=0.0, hi=1.0) == 0.5
    for value in (float("nan"), float("inf"), -0.1, 1.5):
        with pytest.raises(CommandError, match="--x must be a finite number in"):
            check_number("--x", value, lo=0.0, hi=1.0)
    with pytest.raises(CommandError, match="> 0"):
        check_number("--y", 0.0, lo=0.0, lo_open=True)
    target = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt), output_directory(target, False) as work:
        (work / "half.txt").write_text("x")
        raise KeyboardInterrupt
    assert _leftovers(tmp_path) == []
    with output_directory(target, False) as work:
        (work / "done.txt").write_text("x")
    assert _leftovers(target) == ["done.txt"]
    with pytest.raises(CommandError, match="exists"), output_directory(target, False):
        pass
    with output_directory(target, True) as work:  # --force: the old content goes
        (work / "new.txt").write_text("y")
    assert _leftovers(target) == ["new.txt"] and _leftovers(tmp_path) == ["out"]


BAGS = Path(__file__).resolve().parents[2] / "bags"


@pytest.mark.parametrize(("extra", "needle"), [
    (["--max-passes", "0"], "--max-passes"), (["--tol", "-1"], "--tol"),
    (["--min-passes", "5", "--max-passes", "2"], "must not exceed --max-passes"),
    (["--eta-op", "0.2", "nan"], "--eta-op"),
    (["--opacity-smoothing", "1.5"], "--opacity-smoothing"),
    (["--recurrent-cap", "-0.5"], "--recurrent-cap"),
])
def test_sweep_rejects_bad_options(tmp_path: Path, capsys, extra: list[str],
                                   needle: str) -> None:
    _error(capsys, ["sweep", "--model", "unused", "--out", str(tmp_path / "s"), *extra],
           needle)
    assert _leftovers(tmp_path) == []


def test_sweep_and_demo_refuse_existing_directories(tmp_path: Path, capsys) -> None:
    (tmp_path / "s").mkdir()
    _error(capsys, ["sweep", "--model", "unused", "--out", str(tmp_path / "s")], "--force")
    _error(capsys, ["demo", "--out", str(tmp_path / "s")], "--force")
    _error(capsys, ["demo", "--out", str(tmp_path / "d"), "--duration", "16"], "--duration")
    assert _leftovers(tmp_path) == ["s"] and _leftovers(tmp_path / "s") == []


def test_identify_rejects_bad_seed_and_existing_output(tmp_path: Path, capsys) -> None:
    base = ["identify", str(BAGS / "identification"), "--validation", str(BAGS / "validation")]
    _error(capsys, [*base, "--out", str(tmp_path / "m"), "--seed", "-1"], "--seed")
    _error(capsys, [*base, "--out", str(tmp_path / "m"), "--workers", "0"], "--workers")
    (tmp_path / "m").mkdir()
    _error(capsys, [*base, "--out", str(tmp_path / "m")], "exists", "--force")
    assert _leftovers(tmp_path / "m") == []


def test_identify_refuses_a_record_too_short(tmp_path: Path, capsys) -> None:
    short = tmp_path / "short"
    assert main(["record", "--out", str(short), "--duration", "16"]) == 0
    _error(capsys, ["identify", str(short), "--validation", str(BAGS / "validation"),
                    "--out", str(tmp_path / "m"), "--quick"],
           "holds 161 samples (16.0 s)", "at least 1000")
    assert _leftovers(tmp_path) == ["short"]


def test_identify_replaces_with_force_and_warns_on_poor_fit(tmp_path: Path, capsys,
                                                            monkeypatch) -> None:
    import diesel_ros.identification as identification

    def fake_identify(_train, _val, _ts, out: Path, **_kw):
        (out / "model.json").write_text("{}")
        return {"fit": {"train": {"speed": 90.0}, "validation": {"speed": -233.0}}}

    old = tmp_path / "m"
    old.mkdir()
    (old / "speed.png").write_bytes(b"old figure")
    monkeypatch.setattr(identification, "identify_engine", fake_identify)
    capsys.readouterr()
    assert main(["identify", str(BAGS / "identification"), "--validation",
                 str(BAGS / "validation"), "--out", str(old), "--force", "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "warning: validation FIT of speed is -233.0 %" in captured.err
    assert json.loads(captured.out)["fit_units"].startswith("%")
    assert _leftovers(old) == ["model.json"]  # the old figure went with the old model
    assert _leftovers(tmp_path) == ["m"]
