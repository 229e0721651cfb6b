"""A user script that starts semx's workers without the ``if __name__ == "__main__":`` guard
fails at once with one line saying what to do, instead of hanging or printing multiprocessing's
page-long bootstrapping error from every worker."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "examples" / "quickstart-ddpg.yaml"  # DDPG: env workers (the imitation refuses them)

SCRIPTS = {
    "train": """
        from semx.spec import load_spec
        from semx.training import Trainer
        spec = load_spec({spec!r}, overrides=["train.env_workers=1"])
        Trainer(spec, run_dir={run!r}).run()
    """,
    "eval": """
        from semx.evaluation.evaluator import evaluate
        from semx.spec import BaselineSpec, load_spec
        evaluate(load_spec({spec!r}), baselines=[BaselineSpec(name="random")], scenes="val", episodes=1,
                 steps=5, workers=2)
    """,
}


@pytest.mark.parametrize("kind", sorted(SCRIPTS))
def test_a_script_without_the_main_guard_gets_one_clear_error(tmp_path, kind):
    script = tmp_path / f"{kind}_script.py"
    script.write_text(textwrap.dedent(SCRIPTS[kind].format(spec=str(QUICKSTART), run=str(tmp_path / "run"))),
                      encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert "worker" in last and 'if __name__ == "__main__":' in last and "docs/training.md" in last, done.stderr
    assert "bootstrapping phase" not in done.stderr  # the workers left quietly
    assert done.stderr.count("Traceback") == 1  # the parent's exception only
