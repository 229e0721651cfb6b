"""``semx ablate``: grid expansion, bad grids, and a 2×2 grid trained on local processes and on a
real local Ray cluster (same cells, same results, failures reported, finished cells skipped)."""

from __future__ import annotations

import json
import math
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from semx.ablation import expand, grid_from_mapping, load_grid, run_ablation
from semx.ablation.grid import reward_type
from semx.ablation.store import GridStore
from semx.ablation.table import fig5, table3
from semx.cli import app
from semx.errors import SpecError
from tests.helpers.specs import boxes_scene

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()

# a tiny trial: test-boxes at 32×24, two phases of 100 steps, one 20-step evaluation episode
BASE = {
    "seed": 5,
    "scene": boxes_scene(),
    "env": {"width": 32, "height": 24, "state_size": 8, "max_steps": 25, "query_target": "detector"},
    "reward": {"layers": [{"name": "geometric"}, {"name": "objects"}]},
    "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "buffer_size": 500,
              "learning_starts": 20},
    "curriculum": [{"name": "geometric", "weights": {"geometric": 1.0}, "steps": 100},
                   {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 100}],
    "train": {"checkpoint_every": 10_000, "log_every": 100, "tensorboard": False},
}

GRID = {
    "base": "base.yaml",
    "axes": {
        "env.state_size": [8, 16],
        "reward": {
            "geom+obj": {"info": "plain"},
            "geom+obj+acc": {
                "reward.layers": [{"name": "geometric"}, {"name": "objects"}, {"name": "accuracy"}],
                "curriculum.1.weights": {"accuracy": 0.75},
                "info": "accuracy added",
            },
        },
    },
    "seeds": 1,
    "eval": {"scenes": "test", "episodes": 1, "max_steps": 20},
}

# What a test may make a trial do: the trial function below reads this file next to it.
FAULTS = textwrap.dedent('''
    import json, os, signal
    from pathlib import Path
    from semx.ablation.trial import train_and_evaluate

    PLAN = Path(__file__).with_name("faults.json")

    def faulty(spec_data, run_dir, threads):
        plan = json.loads(PLAN.read_text())
        key = Path(run_dir).name
        if key in plan.get("kill", []):
            os.kill(os.getpid(), signal.SIGKILL)
        if key in plan.get("raise", []):
            raise RuntimeError("injected crash")
        if key in plan.get("raise_once", []):
            marker = PLAN.with_name("raised-" + key)
            if not marker.exists():
                marker.write_text("1")
                raise RuntimeError("injected crash, first attempt only")
        return train_and_evaluate(spec_data, run_dir, threads)
''')


def write_grid(folder: Path, grid: dict = GRID, base: dict = BASE) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(base))
    path = folder / "grid.yaml"
    path.write_text(yaml.safe_dump(grid, sort_keys=False))
    return path


def fault_module(folder: Path, monkeypatch, plan: dict):
    """An importable module with a trial function that kills or fails the trials in ``plan``."""
    mod_dir = folder / "faultmod"
    mod_dir.mkdir(parents=True, exist_ok=True)
    (mod_dir / "semx_test_faults.py").write_text(FAULTS)
    (mod_dir / "faults.json").write_text(json.dumps(plan))
    monkeypatch.syspath_prepend(str(mod_dir))  # spawn-ed workers get the driver's sys.path
    sys.modules.pop("semx_test_faults", None)
    import semx_test_faults

    return semx_test_faults


def summaries(result) -> dict[str, dict]:
    return {k: r["summary"] for k, r in result.results.items() if r["status"] == "completed"}


# --------------------------------------------------------------------------------------------
# Expansion (pure) and bad grids
# --------------------------------------------------------------------------------------------


def test_expand_is_the_product_with_seeds_info_and_spec_hash_keys():
    grid = grid_from_mapping({**GRID, "base": BASE, "seeds": 2}, "g.yaml")
    cells = expand(grid)
    assert [c.id for c in cells] == [1, 2, 3, 4]
    assert [(c.input_shape, c.reward_type) for c in cells] == [
        (8, "geom + obj"), (8, "geom + obj + acc"), (16, "geom + obj"), (16, "geom + obj + acc")]
    assert [c.info for c in cells] == ["plain", "accuracy added"] * 2
    acc = cells[1].spec
    assert [layer.name for layer in acc.reward.layers] == ["geometric", "objects", "accuracy"]
    assert acc.curriculum[1].weights == {"geometric": 0.25, "objects": 0.75, "accuracy": 0.75}
    assert acc.eval.scenes == "test" and acc.eval.max_steps == 20
    for cell in cells:
        assert [t.seed for t in cell.trials] == [5, 6]  # the base seed, then +1
        assert all(t.key == t.spec.spec_hash() for t in cell.trials)
    keys = [t.key for c in cells for t in c.trials]
    assert len(set(keys)) == 8
    # pure: the same grid expands to the same keys, and expanding changed nothing in it
    assert [t.key for c in expand(grid) for t in c.trials] == keys
    assert grid.base == BASE


def test_cells_pick_combinations_and_value_axes_take_a_path():
    grid = grid_from_mapping({
        "base": BASE,
        "axes": {"input_shape": {"path": "env.state_size", "values": [8, 16]},
                 "scenes": {"few": {"scene.scenes": "boxes-01"}, "more": {"scene.scenes": "train",
                                                                          "env.domain_randomization.textures": True}}},
        "cells": [{"input_shape": 8, "scenes": "few", "info": "small"}, {"input_shape": 16, "scenes": "more"}],
    }, "g.yaml")
    cells = expand(grid)
    assert [(c.input_shape, c.choices["scenes"], c.info) for c in cells] == [
        (8, "few", "small"), (16, "more", "input_shape=16, scenes=more")]
    assert cells[1].spec.env.domain_randomization.textures is True
    assert cells[1].spec.env.domain_randomization.lights is False  # a mapping is merged, not replaced


def test_bad_grids_report_every_problem_with_its_field():
    with pytest.raises(SpecError) as err:
        expand(grid_from_mapping({
            "base": BASE, "axes": {"env.state_size": [8, 0]},
            "cells": [{"env.state_size": 8}, {"env.state_sise": 0}, {"env.state_size": 99}],
        }, "g.yaml"))
    lines = err.value.lines()
    assert "g.yaml: cells[1].env.state_sise: no axis named 'env.state_sise' (did you mean 'env.state_size'?); " \
           "axes: env.state_size" in lines
    assert any(line.startswith("g.yaml: cells[2].env.state_size: '99' is not one of the axis's values") for line in lines)
    with pytest.raises(SpecError) as err:
        expand(grid_from_mapping({"base": BASE, "axes": {"env.state_size": [8, 0]}}, "g.yaml"))
    assert err.value.lines() == ["g.yaml: env.state_size: Input should be greater than or equal to 1 "
                                 "(in cell 2: env.state_size=0)"]
    with pytest.raises(SpecError) as err:
        grid_from_mapping({"base": BASE, "axis": {}, "seeds": 0}, "g.yaml")
    assert sorted(err.value.lines()) == ["g.yaml: axis: unknown field",
                                         "g.yaml: seeds: a seed count must be 1..1000"]
    with pytest.raises(SpecError) as err:
        expand(grid_from_mapping({"base": BASE, "axes": {"agent.device": ["cpu"], "x": {"a": {}, "b": {}}}}, "g.yaml"))
    assert "cells 1 and 2 resolve to the same run spec" in err.value.lines()[0]


def test_grid_overrides_follow_the_spec_rules(tmp_path):
    """``--set`` on a grid reads values with the spec files' reader and takes either path form,
    as ``--set`` on a spec does."""
    path = write_grid(tmp_path)
    cells = expand(load_grid(path, ["curriculum[1].steps=50", "agent.noise={sigma: 0.1}"]))
    assert {(c.spec.curriculum[1].steps, c.spec.agent.noise.sigma) for c in cells} == {(50, 0.1)}
    with pytest.raises(SpecError) as err:
        load_grid(path, ["agent.gamma=.nan", "env.width=064", "x=!!python/name:os.system"])
    assert [(p.source, p.path) for p in err.value.problems] == [
        ("--set", "agent.gamma"), ("--set", "env.width"), ("--set", "x")]
    with pytest.raises(SpecError) as err:
        expand(load_grid(path, ["curriculum.5.steps=1"]))
    assert err.value.lines() == ["--set: curriculum.5.steps: curriculum is a list of 2; '5' is not an index into it"]
    with pytest.raises(SpecError) as err:
        expand(grid_from_mapping({"base": BASE, "set": {"env.action_space": "discrete"}}, "g.yaml"))
    assert [p.path for p in err.value.problems] == ["env.action_space"]  # a cell semx cannot train


def test_cli_bad_grid_is_one_line_per_problem_and_exit_2(tmp_path):
    path = write_grid(tmp_path, {**GRID, "seeds": -1, "colour": "red"})
    result = runner.invoke(app, ["ablate", str(path), "--dry-run"])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert f"{path}: colour: unknown field" in lines
    assert any(line.startswith(f"{path}: seeds") for line in lines)
    assert "Traceback" not in result.output
    bad_base = write_grid(tmp_path / "b", GRID, {**BASE, "seed": -3})
    result = runner.invoke(app, ["ablate", str(bad_base)])
    assert result.exit_code == 2
    assert result.stderr.strip() == f"{bad_base.parent / 'base.yaml'}: seed: Input should be greater than or equal to 0"
    result = runner.invoke(app, ["ablate", str(tmp_path / "missing.yaml")])
    assert result.exit_code == 2 and result.stderr.strip() == f"{tmp_path / 'missing.yaml'}: no such file"


def test_dry_run_lists_the_cells_and_trains_nothing(tmp_path):
    path = write_grid(tmp_path)
    out = tmp_path / "out"
    result = runner.invoke(app, ["ablate", str(path), "--dry-run", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "4 cells, 4 trials" in result.stdout and "accuracy" in result.stdout and "1 new" in result.stdout
    assert not out.exists()


def test_example_grid_is_the_papers_five_rows():
    grid = load_grid(ROOT / "examples" / "ablation.yaml")
    cells = expand(grid)
    assert [(c.input_shape, c.reward_type) for c in cells] == [
        (37, "geom + obj"), (73, "geom + obj"), (37, "geom + obj + acc"), (73, "geom + obj + acc"),
        (128, "geom + obj")]
    assert all(c.spec.env.query_target == "detector" for c in cells)
    assert cells[3].spec.env.domain_randomization.textures and not cells[0].spec.env.domain_randomization.textures
    assert len({len(c.trials) for c in cells}) == 1 and len(cells[0].trials) >= 2
    total = sum(c.spec.total_steps() for c in cells) * len(cells[0].trials)
    assert total <= 150_000  # what 2 cores train in well under an hour (docs/ablation.md)


def test_the_mask_query_screen_varies_only_the_mask_and_evaluates_on_val():
    cells = expand(load_grid(ROOT / "examples" / "screens" / "mask-query.yaml"))
    assert [c.spec.env.mask_query for c in cells] == [False, True]
    assert all(c.spec.eval.scenes == "val" and c.spec.eval.episodes == 4 for c in cells)
    assert [t.seed for t in cells[0].trials] == [t.seed for t in cells[1].trials] == [0, 1, 2]
    # the two cells differ in env.mask_query alone
    off, on = (c.spec.model_dump(mode="json") for c in cells)
    assert {k for k in off if off[k] != on[k]} == {"env"}
    assert {k for k in off["env"] if off["env"][k] != on["env"][k]} == {"mask_query"}


@pytest.mark.parametrize("config", ["explore-imitate-10k", "quickstart"])
def test_the_seed_grid_trains_its_configuration_unchanged_on_the_evidence_protocol(config):
    """examples/<config>-seeds.yaml: one cell, the protocol's 10 seeds, each trial the
    configuration's own spec and seed (tensorboard off) evaluated on the protocol benchmarks/learning.py uses."""
    from semx.spec import PROTOCOL, load_spec

    grid = load_grid(ROOT / "examples" / f"{config}-seeds.yaml")
    assert grid.name == config  # the grid's output folder, runs/ablations/<config>
    (cell,) = expand(grid)
    assert [t.seed for t in cell.trials] == list(range(PROTOCOL.min_seeds))
    for trial in cell.trials:
        own = load_spec(ROOT / "examples" / f"{config}.yaml", [f"seed={trial.seed}"]).model_dump(mode="json")
        got = trial.spec.model_dump(mode="json")
        assert {k for k in own if own[k] != got[k]} == {"train", "eval"}
        assert {k for k in own["train"] if own["train"][k] != got["train"][k]} == {"tensorboard"}
        e = trial.spec.eval
        assert (e.scenes, e.episodes, e.max_steps, e.seed) == (PROTOCOL.scenes, PROTOCOL.episodes, PROTOCOL.steps,
                                                              PROTOCOL.seed)
        assert e.acting == "sampled" and e.detections == "every_step"


def test_table3_and_fig5_from_stored_results(tmp_path):
    cells = expand(grid_from_mapping({**GRID, "base": BASE, "seeds": 2}, "g.yaml"))
    results = {}
    for cell in cells:
        for i, t in enumerate(cell.trials):
            results[t.key] = {"status": "completed", "summary": {"max_pl": 1.0 + i, "tdo": 10.0 * cell.id, "tdc": 2.0}}
    bad = cells[3].trials
    results[bad[0].key] = {"status": "failed", "error": "RuntimeError: x"}
    results[bad[1].key] = {"status": "failed", "error": "RuntimeError: x"}
    t = table3(cells, results)
    assert [c.title for c in t.columns] == ["ID", "Input Shape", "Reward Type", "Max PL", "TDO", "TDC", "Info", "Seeds"]
    row = t.rows[0]
    assert row["max_pl"].mean == 1.5 and row["max_pl"].n == 2 and row["max_pl"].ci95 > 0
    assert row["tdo"].mean == 10.0 and math.isclose(row["tdo"].ci95, 0.0)
    assert t.rows[3]["max_pl"] == "failed" and t.rows[3]["seeds"] == "0/2 (2 failed)"
    png = fig5(tmp_path / "fig5.png", cells, results)
    assert png.stat().st_size > 10_000


# --------------------------------------------------------------------------------------------
# The grid trained: local processes, then a real local Ray cluster
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid_path(tmp_path_factory):
    return write_grid(tmp_path_factory.mktemp("grid"))


@pytest.fixture(scope="module")
def keys(grid_path):
    return [t.key for c in expand(load_grid(grid_path)) for t in c.trials]


@pytest.fixture(scope="module")
def local_results(grid_path, keys, tmp_path_factory):
    """The grid on 2 local workers, its second cell's worker killed; then again, then once more."""
    mp = pytest.MonkeyPatch()
    try:
        faults = fault_module(tmp_path_factory.mktemp("faults"), mp, {"kill": [keys[1]]})
        out = grid_path.parent / "local"
        first = run_ablation(grid_path, executor="local", workers=2, max_failures=0, output_dir=out,
                             trial_fn=faults.faulty)
    finally:
        mp.undo()
    second = run_ablation(grid_path, executor="local", workers=2, output_dir=out)
    cli = runner.invoke(app, ["ablate", str(grid_path), "-o", str(out), "--quiet"])
    return first, second, cli, out


def test_local_a_killed_worker_fails_its_cell_and_the_others_finish(local_results, keys):
    first, _, _, out = local_results
    assert first.trained == 4
    assert {k: r["status"] for k, r in first.results.items()} == {
        keys[0]: "completed", keys[1]: "failed", keys[2]: "completed", keys[3]: "completed"}
    (cell, seed, key, error), = first.failed
    assert cell.id == 2 and key == keys[1] and error == "worker process died (killed by SIGKILL)"
    assert first.table.rows[1]["max_pl"] == "failed" and first.table.rows[0]["seeds"] == "1"


def test_local_second_run_retries_only_the_failed_cell_and_a_third_trains_nothing(local_results, keys):
    first, second, cli, out = local_results
    assert (second.trained, second.cached) == (1, 3)
    assert all(r["status"] == "completed" for r in second.results.values())
    for k in (keys[0], keys[2], keys[3]):
        assert second.results[k] == first.results[k]  # untouched
    assert cli.exit_code == 0, cli.output
    assert "trained 0 trial(s), 4 already done" in cli.stdout and "Reward" in cli.stdout
    for name in ("table3.csv", "table3.json", "table3.md", "fig5.png", "grid.json"):
        assert (out / name).is_file()
    rows = json.loads((out / "table3.json").read_text())["rows"]
    assert [r["input_shape"] for r in rows] == [8, 8, 16, 16]
    assert set(rows[0]["max_pl"]) == {"mean", "ci95", "n"}
    run = out / "runs" / keys[0]
    assert (run / "spec.yaml").is_file() and (run / "checkpoints" / "phase-2.pt").is_file()
    assert not list((run / "checkpoints").glob("step-*.pt"))
    assert len((run / "eval" / "episodes.jsonl").read_text().splitlines()) == 1


@pytest.fixture(scope="module")
def ray_results(grid_path, keys, local_results, tmp_path_factory):
    """The same grid on Ray: a local cluster started by the executor, a crash retried by Ray,
    one cell failing every attempt; then again on a cluster the test started itself."""
    ray = pytest.importorskip("ray")
    mp = pytest.MonkeyPatch()
    try:
        faults = fault_module(tmp_path_factory.mktemp("rayfaults"), mp,
                              {"raise_once": [keys[2]], "raise": [keys[3]]})
        ray.cloudpickle.register_pickle_by_value(faults)  # Ray workers cannot import it by name
        out = grid_path.parent / "ray"
        first = run_ablation(grid_path, executor="ray", workers=2, max_failures=1, output_dir=out,
                             trial_fn=faults.faulty)
        assert not ray.is_initialized()  # the cluster it started is shut down
    finally:
        mp.undo()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        second = run_ablation(grid_path, executor="ray", output_dir=out)
        third = run_ablation(grid_path, executor="ray", output_dir=out)
        assert ray.is_initialized()  # a cluster it did not start is left running
    finally:
        ray.shutdown()
    return first, second, third


def test_ray_retries_a_crash_and_reports_a_cell_that_always_fails(ray_results, keys):
    first, _, _ = ray_results
    status = {k: r["status"] for k, r in first.results.items()}
    assert status == {keys[0]: "completed", keys[1]: "completed", keys[2]: "completed", keys[3]: "failed"}
    (cell, _, key, error), = first.failed
    assert cell.id == 4 and error == "RuntimeError: injected crash"
    assert first.executor_info["started_cluster"] is True


def test_ray_and_local_give_the_same_cells_and_results(ray_results, local_results, keys):
    _, second, third = ray_results
    local = local_results[1]
    assert (second.trained, second.cached) == (1, 3)
    assert (third.trained, third.cached) == (0, 4)
    assert [c.label for c in second.cells] == [c.label for c in local.cells]
    assert summaries(second) == summaries(local)  # same spec and seed: the same numbers
    assert set(summaries(local)) == set(keys)
    run = second.output / "runs" / keys[3]
    assert (run / "checkpoints" / "phase-2.pt").is_file() and (run / "eval" / "episodes.jsonl").is_file()


def test_missing_ray_is_an_install_hint(monkeypatch, tmp_path):
    import builtins

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    path = write_grid(tmp_path)
    result = runner.invoke(app, ["ablate", str(path), "-e", "ray", "-o", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "pip install 'ray" in result.stderr and "Traceback" not in result.output


def test_reward_type_names_the_last_phase_layers():
    cells = expand(grid_from_mapping({"base": BASE}, "g.yaml"))
    assert reward_type(cells[0].spec) == "geom + obj" and cells[0].label == "base"
    store = GridStore("nowhere")
    assert store.status(cells[0].trials[0].key) == "new"
