"""The command line: commands, help on every option, exit codes and one-line errors."""

import json
import subprocess
import sys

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

    import semx.cli._display as display
    from semx.evaluation.tables import Column, Table

    cols = [Column("label", "Policy")] + [Column(f"m{i}", f"Measure {i}", "m") for i in range(8)]
    rows = [{"label": f"Phase {k}", **{f"m{i}": 1234.5678 for i in range(8)}} for k in (1, 2, 3)]
    table = Table("t", "T", cols, rows)
    for width, transposed in ((80, True), (250, False)):
        monkeypatch.setattr(display, "console", Console(width=width, record=True))
        display.console.print(display.fitting(table))
        text = display.console.export_text()
        assert max(len(line) for line in text.splitlines()) <= width
        assert ("Measure 7 (m)" in text.splitlines()[-2]) is transposed  # measures down the side
        assert "1234.57" in text  # no number broken across lines


# --------------------------------------------------------------------------------------------
# Bad input is one bounded line per problem, exit 2, no run folder (issue 13)
# --------------------------------------------------------------------------------------------


def test_validate_ok_line_is_bounded_and_fast(tmp_path):
    import time

    phases = [{"name": f"{i:03d}" + "p" * 96, "steps": 1} for i in range(1000)]
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump({"reward": {"layers": []}, "curriculum": phases}))
    t0 = time.process_time()  # CPU time, so that a busy machine does not fail it
    result = invoke("validate", "--no-plugins", str(path))
    assert result.exit_code == 0, result.output
    assert time.process_time() - t0 < 5
    out = result.stdout.strip()
    assert out.startswith(f"ok {path}: 1000 phases: 000pppp") and out.endswith(", ... and 990 more")
    assert len(out) < 1000 and out.count("\n") == 0


def test_validate_ok_line_is_not_rich_markup(tmp_path):
    path = tmp_path / "markup.yaml"
    path.write_text(yaml.safe_dump({"reward": {"layers": []}, "curriculum": [{"name": "[red]x[/red]", "steps": 1}]}))
    result = invoke("validate", "--no-plugins", str(path))
    assert result.exit_code == 0 and "[red]x[/red] (1 steps)" in result.stdout


def test_a_huge_name_is_not_echoed(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump({"scene": {"plugin": "x" * 900_000}, "detector": {"plugin": "y" * 1000}}))
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    assert len(result.stderr) < 2000 and len(result.stderr.splitlines()) == 2
    assert f"{path}: scene.plugin: " in result.stderr


def test_a_huge_list_prints_a_bounded_number_of_lines(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("curriculum: [" + ", ".join(["1"] * 999) + "]\n")
    result = invoke("validate", "--no-plugins", str(path))
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 51 and lines[-1] == f"{path}: ... and 949 more problems"
    assert all(line.startswith(f"{path}: ") for line in lines)
    path.write_text("curriculum: [" + ", ".join(["1"] * 200_000) + "]\n")
    result = invoke("validate", "--no-plugins", str(path))
    assert result.exit_code == 2 and len(result.stderr.splitlines()) == 1
    assert "more than 20000 values" in result.stderr


def test_validate_resolves_scene_selectors(tmp_path):
    path = tmp_path / "scenes.yaml"
    path.write_text(yaml.safe_dump({
        "scene": {"scenes": "kitchen-7"},
        "curriculum": [{"name": "a", "steps": 5, "weights": {"geometric": 1.0}, "scenes": ["train", "bedroom-30", "attic"]}],
        "eval": {"scenes": "kitchn-*"},
    }))
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert lines[0].startswith(f"{path}: scene.scenes: unknown scene 'kitchen-7' (did you mean 'kitchen-07'?)")
    assert lines[1].startswith(f"{path}: curriculum[0].scenes: unknown scene 'attic'")
    assert lines[2].startswith(f"{path}: eval.scenes: scene glob 'kitchn-*' matches no scene")
    assert len(lines) == 3


def test_train_refuses_a_bad_scene_selector_before_any_folder(tmp_path):
    path = tmp_path / "train.yaml"
    path.write_text(yaml.safe_dump({"output_dir": str(tmp_path / "runs"), "scene": {"scenes": "kitchen-7"}}))
    result = invoke("train", str(path))
    assert result.exit_code == 2
    assert result.stderr.startswith(f"{path}: scene.scenes: unknown scene 'kitchen-7'")
    assert not (tmp_path / "runs").exists()


def test_a_file_name_too_long_is_one_line(tmp_path):
    long = tmp_path / ("a" * 300 + ".yaml")
    for args in (("validate", str(long)), ("train", str(long)), ("report", str(long)), ("eval", str(long))):
        result = invoke(*args)
        assert result.exit_code == 2, (args, result.output)
        (line,) = result.stderr.splitlines()
        assert "file name too long" in line and len(line) < 500, line
        assert "Usage" not in result.output and "Traceback" not in result.output


def test_an_unreadable_folder_or_file_is_one_line(tmp_path, monkeypatch):
    from pathlib import Path

    path = tmp_path / "locked" / "spec.yaml"
    path.parent.mkdir()
    path.write_text("seed: 1\n")

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "exists", denied)  # what a folder without search permission does
    result = invoke("validate", str(path))
    assert (result.exit_code, result.stderr) == (2, f"{path}: cannot read: Permission denied\n")
    monkeypatch.undo()
    import builtins

    real_open = builtins.open
    monkeypatch.setattr(builtins, "open", lambda f, *a, **k: denied(Path(f)) if str(f) == str(path) else real_open(f, *a, **k))
    result = invoke("validate", str(path))
    assert (result.exit_code, result.stderr) == (2, f"{path}: cannot read: Permission denied\n")


def test_an_os_error_about_a_path_is_exit_2(monkeypatch):
    from semx.cli._common import handles_errors

    demo = typer.Typer()

    @demo.command()
    @handles_errors
    def locked() -> None:
        """Fail like a folder without permission would."""
        raise PermissionError(13, "Permission denied", "/some/run")

    monkeypatch.delenv("SEMX_DEBUG", raising=False)
    result = runner.invoke(demo, [])
    assert (result.exit_code, result.stderr) == (2, "/some/run: Permission denied\n")


def test_an_output_dir_that_is_a_file(tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    path = tmp_path / "od.yaml"
    path.write_text(yaml.safe_dump({"output_dir": str(blocker)}))
    result = invoke("validate", str(path))
    assert (result.exit_code, result.stderr) == (2, f"{path}: output_dir: '{blocker}' is a file, not a folder\n")
    result = invoke("train", str(path))
    assert (result.exit_code, result.stderr) == (2, f"{path}: output_dir: '{blocker}' is a file, not a folder\n")
    path.write_text(yaml.safe_dump({"output_dir": str(blocker / "runs")}))
    result = invoke("train", str(path))
    assert result.exit_code == 2 and f"{path}: output_dir: '{blocker / 'runs'}' is inside " in result.stderr
    result = invoke("train", str(tmp_path / "od.yaml"), "--output-dir", str(blocker))
    assert (result.exit_code, result.stderr) == (2, f"--output-dir: '{blocker}' is a file, not a folder\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-folder", "od.yaml"]


def test_a_spec_file_name_with_a_space_gets_a_valid_run_name(tmp_path, monkeypatch):
    import semx.training.trainer

    class Stop(Exception):
        pass

    seen = {}

    def trainer(spec, run_dir, **_):
        seen["run_dir"] = run_dir
        from semx.errors import SemxError

        raise SemxError("stopped here by the test")

    monkeypatch.setattr(semx.training.trainer, "Trainer", trainer)
    path = tmp_path / "my run (copy).yaml"
    path.write_text(yaml.safe_dump({"output_dir": str(tmp_path / "runs")}))
    result = invoke("train", str(path))
    assert result.stderr == "stopped here by the test\n"
    from pathlib import Path

    name = Path(seen["run_dir"]).name
    assert name.startswith("my-run-copy-") and "--name" not in result.output


def test_default_run_name():
    from semx.training.run_folder import default_run_name

    assert default_run_name("given", "a b.yaml") == "given"
    assert default_run_name(None, "/x/a b.yaml").startswith("a-b-")
    assert default_run_name(None, "/x/" + "é" * 10 + ".yaml").startswith("spec-")
    assert len(default_run_name(None, "z" * 250 + ".yaml")) < 100


def test_plugin_tables_keep_the_entry_point_group(monkeypatch):
    import semx.cli.plugins_cmd as plugins_cmd
    from semx.registry import Registry

    class Broken:
        """A reward layer whose instance has no `score`."""

        Params = type("Params", (__import__("pydantic").BaseModel,), {})
        requires = frozenset()

        def __init__(self, params, ctx):
            self.score = "not a method"

        def reset(self):
            pass

        def score(self, step):  # noqa: F811 - shadowed by the instance attribute on purpose
            pass

    class WithBroken(Registry):
        def __init__(self):
            super().__init__()
            self.register("reward_layer", "half-built", Broken)

    monkeypatch.setattr(plugins_cmd, "Registry", WithBroken)
    monkeypatch.setenv("COLUMNS", "400")
    result = invoke("plugins", "check", "--kind", "reward_layer")
    assert result.exit_code == 1
    assert "[semx.reward_layers] half-built" in result.stdout
    assert "`score` is not callable" in result.stdout
    result = invoke("plugins", "list", "--kind", "reward_layer")
    assert result.exit_code == 0 and "half-built" in result.stdout


def test_validate_builds_plugins_and_names_the_field(tmp_path, monkeypatch):
    import semx.cli.validate_cmd as validate_cmd
    from pydantic import BaseModel

    from semx.protocols import LayerOutput
    from semx.registry import Registry

    class OddParams(BaseModel):
        model_config = {"extra": "forbid"}
        requires: str = "vlm"

    class Odd:
        """Its class honours the protocol; what it builds declares `requires` as a string."""

        Params = OddParams
        requires = frozenset()

        def __init__(self, params, ctx):
            self.requires = params.requires

        def reset(self):
            pass

        def score(self, step):
            return LayerOutput(0.0)

    class WithOdd(Registry):
        def __init__(self):
            super().__init__()
            self.register("reward_layer", "odd", Odd)

    monkeypatch.setattr(validate_cmd, "Registry", WithOdd)
    path = tmp_path / "odd.yaml"
    path.write_text(yaml.safe_dump({"reward": {"layers": [{"name": "o", "plugin": "odd"}]},
                                    "curriculum": [{"name": "a", "steps": 5, "weights": {"o": 1.0}}]}))
    result = invoke("validate", str(path))
    assert result.exit_code == 2
    (line,) = result.stderr.splitlines()
    assert line.startswith(f"{path}: reward.layers[0].plugin: plugin <in-process> - [semx.reward_layers] odd = ")
    assert "does not honour the reward_layer protocol: `requires` is str, not a set of strings" in line
    path.write_text(yaml.safe_dump({"reward": {"layers": [{"name": "o", "plugin": "odd", "params": {"requires": "gps"}}]},
                                    "curriculum": [{"name": "a", "steps": 5, "weights": {"o": 1.0}}]}))
    assert "`requires` is str" in invoke("validate", str(path)).stderr


def test_the_closing_summary_reads_at_80_columns(monkeypatch):
    """The quickstart's closing summary (Table 1 columns and the paired differences) at 80 columns:
    no line longer, no label cut short with '…', every number whole; phases as P1–P3 with a legend."""
    import random

    from rich.console import Console

    import semx.cli._display as display
    from semx.evaluation.evaluator import SUMMARY_COLUMNS, summary_paired
    from semx.evaluation.metrics import EpisodeRecord
    from semx.evaluation.tables import evaluation_tables

    rng = random.Random(0)
    labels = [("Phase 1 (geometric)", 1), ("Phase 2 (object-aware)", 2), ("Phase 3 (semantic)", 3),
              ("random", None), ("frontier", None)]
    records = [EpisodeRecord(label, f"kitchen-{s:02d}", 0, s, steps=100, path_length_m=rng.uniform(2, 14),
                             tdo=rng.randint(8000, 15000), tcs=rng.uniform(5000, 8000), mc=rng.uniform(0.5, 0.6),
                             detector_frames=100, unique_instances=rng.randint(10, 16), coverage=rng.uniform(0.4, 0.9),
                             collisions=rng.randint(0, 9), vlm_queries=rng.randint(0, 30), phase=phase,
                             training_seed=0 if phase else None)
               for label, phase in labels for s in range(32)]
    tables = evaluation_tables(records)
    summary = [tables[0].subset(SUMMARY_COLUMNS, title="Evaluation summary (Table 1 layout)"),
               summary_paired(next(t for t in tables if t.name == "paired"), 32)]
    monkeypatch.setattr(display, "console", Console(width=80, record=True))
    for table in summary:
        display.console.print(display.fitting(table))
    text = display.console.export_text()
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 80
    assert "…" not in text
    assert "P1 = Phase 1 (geometric)" in " ".join(lines) and "│ P3 " in text
    assert any("frontier" in line and "Cov (%)" in line for line in lines)  # a paired row keeps its columns
