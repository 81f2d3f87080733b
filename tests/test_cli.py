"""The command-line tools: every bad input of issue 14's table gives one line on stderr,
exit code 2 and leaves nothing behind; help shows defaults; imports stay lazy."""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap

import pytest

from gait_envs import __version__, cli
from gait_envs.commandline import json_object


def run_cli(argv, capsys):
    """(exit code, stdout, stderr) of ``gait-reproduce argv`` run in-process."""
    try:
        code = cli.main(argv)
    except SystemExit as stop:  # argparse's own exits (errors, --help, --version)
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, out, err, *needles):
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gait-reproduce")
    assert "error:" in lines[0] and "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]


def _unwritable_folder(tmp_path):
    """A folder in which no file can be created: read-only by mode, or (as root, whom modes
    do not stop) /proc/self, where no regular file can be made."""
    folder = tmp_path / "readonly"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        (folder / "probe").write_text("x")
    except OSError:
        return folder
    (folder / "probe").unlink()
    return "/proc/self"


def test_read_only_output_folder_fails_before_the_run(tmp_path, capsys, monkeypatch):
    from gait_envs.studies import jog

    monkeypatch.setattr(jog, "run_jog", lambda **_: pytest.fail("the jog ran despite an unwritable --out"))
    target = os.path.join(str(_unwritable_folder(tmp_path)), "jog")
    assert_one_line_error(*run_cli(["jog", "--out", target], capsys), "--out", "cannot write")
    assert not os.path.exists(target)


def test_out_naming_an_existing_file(tmp_path, capsys):
    path = tmp_path / "taken"
    path.write_text("keep me")
    assert_one_line_error(*run_cli(["jog", "--out", str(path)], capsys), "not a folder")
    assert path.read_text() == "keep me" and sorted(os.listdir(tmp_path)) == ["taken"]


@pytest.mark.parametrize("argv, needle", [
    (["sprint20m", "--bounds-scale", "-1"], "--bounds-scale"),
    (["reflex-walk", "--duration", "-1"], "--duration"),
    (["jog", "--distance", "-5"], "--distance"),
    (["jog", "--distance", "nan"], "--distance"),
    (["sprint20m", "--multistart", "-2"], "--multistart"),
    (["reflex-walk", "--params", '{"nope": 1}'], "nope"),
    (["reflex-walk", "--params", '{"G_SOL": "high"}'], "G_SOL"),
    (["reflex-walk", "--params", "[1, 2]"], "--params"),
    (["reflex-walk", "--params", "missing.json"], "--params"),
])
def test_bad_study_arguments_leave_nothing(argv, needle, tmp_path, capsys):
    out = tmp_path / "out"
    assert_one_line_error(*run_cli(argv + ["--out", str(out)], capsys), needle)
    assert not out.exists()


def test_params_takes_an_inline_object_or_a_file(tmp_path):
    assert json_object('{"G_SOL": 1.2}') == {"G_SOL": 1.2}
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"k_p": 2.0}))
    assert json_object(str(path)) == {"k_p": 2.0}
    args = cli.build_parser("reflex-walk").parse_args(["reflex-walk", "--params", '{"G_SOL": 1.2}'])
    assert args.params == {"G_SOL": 1.2}
    with pytest.raises(argparse.ArgumentTypeError):
        json_object("{not json")


def test_a_failing_run_removes_what_it_wrote(tmp_path, capsys, monkeypatch):
    from gait_envs.studies import jog

    def half_done(args):
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "solution.npz").write_bytes(b"partial")
        raise RuntimeError("the PD jog did not finish")

    monkeypatch.setattr(jog, "run", half_done)
    fresh = tmp_path / "fresh"
    assert_one_line_error(*run_cli(["jog", "--out", str(fresh)], capsys), "did not finish")
    assert not fresh.exists()
    used = tmp_path / "used"
    used.mkdir()
    (used / "summary.json").write_text("{}")
    assert_one_line_error(*run_cli(["jog", "--out", str(used)], capsys), "did not finish")
    assert sorted(os.listdir(used)) == ["summary.json"]  # an earlier result stays, the new partial file goes


def test_help_shows_defaults_and_every_option_has_help(capsys):
    for study in ("jog", "reflex-walk", "sprint20m"):
        parser = cli.build_parser(study)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[study]
        for action in sub._actions:
            assert action.help, f"{study} {action.option_strings} has no help"
        code, out, _ = run_cli([study, "--help"], capsys)
        assert code == 0 and "(default: out/" in out
    code, out, _ = run_cli(["sprint20m", "--help"], capsys)
    assert "(default: 250)" in " ".join(out.split())  # --stage-iterations


def test_rl_commands_document_every_option(capsys):
    pytest.importorskip("stable_baselines3")
    from gait_envs.agents import compare, evaluate, train

    for module in (train, evaluate, compare):
        parser = module.build_parser()
        for action in parser._actions:
            assert action.help, f"{parser.prog} {action.option_strings} has no help"
        with pytest.raises(SystemExit) as stop:
            parser.parse_args(["--version"])
        assert stop.value.code == 0 and __version__ in capsys.readouterr().out
    assert "(default: 0)" in train.build_parser().format_help()  # --seed


def test_version(capsys):
    code, out, _ = run_cli(["--version"], capsys)
    assert code == 0 and out.strip() == f"gait-reproduce {__version__}"


def _python(code: str, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], capture_output=True, text=True,
                          timeout=120, env=env, cwd="/")


def test_reproduce_help_imports_no_study_and_no_casadi():
    proc = _python("""
        import sys
        from gait_envs.cli import main
        try:
            main(["--help"])
        except SystemExit:
            pass
        loaded = sorted(m for m in sys.modules if m.startswith(("casadi", "gait_envs.studies.", "mujoco")))
        print(loaded, file=sys.stderr)
    """)
    assert proc.returncode == 0 and "jog" in proc.stdout and "sprint20m" in proc.stdout
    assert proc.stderr.strip() == "[]"


@pytest.mark.parametrize("command", ["train_main", "eval_main"])
def test_rl_commands_without_the_rl_extra(command):
    proc = _python(f"""
        import sys
        sys.modules["stable_baselines3"] = None  # as if the rl extra were not installed
        from gait_envs import cli
        sys.exit(cli.{command}(["--help"]))
    """)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'gait_envs[rl]'" in lines[0] and "stable_baselines3" in lines[0]


def test_python_m_gait_envs_lists_what_is_there():
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-m", "gait_envs"], capture_output=True, text=True, timeout=120,
                          env=env, cwd="/")
    assert proc.returncode == 0, proc.stderr
    for name in ("Sprint20m-v0", "MaxSpeed-v0", "Walk-v0", "jog", "reflex-walk", "sprint20m", "gait-reproduce",
                 "gait-train"):
        assert name in proc.stdout
