"""The command line: commands, help on every option, exit codes and one-line errors."""

import json
import subprocess
import sys

import pytest
import typer
import yaml
from typer.testing import CliRunner

from semx.cli import app
from semx.spec import RunSpec, spec_from_mapping

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, list(args))


def test_help_lists_every_command():
    result = invoke("--help")
    assert result.exit_code == 0
    for command in ("train", "eval", "ablate", "validate", "plugins", "spec", "doctor"):
        assert command in result.stdout


def test_every_option_and_argument_has_help_text():
    root = typer.main.get_command(app)
    missing = []

    def walk(cmd, path):
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, f"{path} {name}")
            return
        if not (cmd.help or "").strip():
            missing.append(f"{path}: command")
        for param in cmd.params:
            if param.name == "help":
                continue
            if not (getattr(param, "help", None) or "").strip():
                missing.append(f"{path}: {param.name}")

    walk(root, "semx")
    assert missing == []


def test_validate_good_spec(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump({"env": {"width": 96, "height": 72}}) + "")
    result = invoke("validate", str(path), "--set", "env.state_size=37")
    assert result.exit_code == 0, result.output
    assert "ok" in result.stdout and "3 phases" in result.stdout


def test_validate_bad_spec_prints_one_line_per_problem(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("seed: -1\nenv:\n  width: 0\n  colour: red\n")
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert f"{path}: seed: Input should be greater than or equal to 0" in lines
    assert f"{path}: env.colour: unknown field" in lines
    assert any(line.startswith(f"{path}: env.width: ") for line in lines)
    assert len(lines) == 3
    assert "Traceback" not in result.output


def test_validate_unknown_plugin_names_field_and_hint(tmp_path):
    path = tmp_path / "plug.yaml"
    path.write_text(yaml.safe_dump({"detector": {"plugin": "orcale-seg"}}))
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    assert f"{path}: detector.plugin: no detector plugin named 'orcale-seg' (did you mean 'oracle-seg'?)" in result.stderr


def test_validate_checks_plugin_params(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"reward": {"layers": [{"name": "objects", "params": {"no_such_param": 1}}]},
                                    "curriculum": [{"name": "a", "steps": 1, "weights": {"objects": 1.0}}]}))
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    assert "reward.layers[0].params.no_such_param: unknown field (plugin reward_layer 'objects')" in result.stderr


def test_missing_spec_file_exits_2(tmp_path):
    result = invoke("validate", str(tmp_path / "missing.yaml"))
    assert result.exit_code == 2
    assert result.stderr.strip() == f"{tmp_path / 'missing.yaml'}: no such file"


def test_spec_schema_is_json_schema():
    result = invoke("spec", "schema")
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    assert schema["title"] == "RunSpec" and "curriculum" in schema["properties"]


def test_spec_defaults_round_trips():
    result = invoke("spec", "defaults")
    assert result.exit_code == 0
    assert spec_from_mapping(yaml.safe_load(result.stdout)) == RunSpec()


def test_ablate_missing_grid_exits_2(tmp_path):
    result = invoke("ablate", str(tmp_path / "grid.yaml"))
    assert result.exit_code == 2
    assert result.stderr.strip() == f"{tmp_path / 'grid.yaml'}: no such file"


def test_console_script_runs_as_a_module():
    done = subprocess.run([sys.executable, "-m", "semx", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "validate" in done.stdout


def test_an_unexpected_error_is_one_line_and_exit_1(monkeypatch):
    from semx.cli._common import handles_errors

    demo = typer.Typer()

    @demo.command()
    @handles_errors
    def boom() -> None:
        """Fail like a bug would."""
        raise ZeroDivisionError("division by zero\nsecond line")

    monkeypatch.delenv("SEMX_DEBUG", raising=False)
    result = runner.invoke(demo, [])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [
        "error: ZeroDivisionError: division by zero",
        "(unexpected; run again with SEMX_DEBUG=1 for the traceback)",
    ]
    assert "Traceback" not in result.output
    monkeypatch.setenv("SEMX_DEBUG", "1")
    result = runner.invoke(demo, [])
    assert isinstance(result.exception, ZeroDivisionError)


def test_wide_tables_are_transposed_to_fit_the_terminal(monkeypatch):
    from rich.console import Console

    import semx.cli.eval_cmd as eval_cmd
    from semx.tables import Column, Table

    cols = [Column("label", "Policy")] + [Column(f"m{i}", f"Measure {i}", "m") for i in range(8)]
    rows = [{"label": f"Phase {k}", **{f"m{i}": 1234.5678 for i in range(8)}} for k in (1, 2, 3)]
    table = Table("t", "T", cols, rows)
    for width, transposed in ((80, True), (250, False)):
        monkeypatch.setattr(eval_cmd, "console", Console(width=width, record=True))
        eval_cmd.console.print(eval_cmd._fitting(table))
        text = eval_cmd.console.export_text()
        assert max(len(line) for line in text.splitlines()) <= width
        assert ("Measure 7 (m)" in text.splitlines()[-2]) is transposed  # measures down the side
        assert "1234.57" in text  # no number broken across lines
