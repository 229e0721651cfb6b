"""What a run does when a reward layer misbehaves (it raises or scores NaN), and layer metrics
reaching metrics.jsonl and TensorBoard."""

from __future__ import annotations


import pytest
import torch


from tests.helpers.runs import cli_train, meta, records, spec_dict

torch.set_num_threads(1)



# -- 3. a reward layer that raises ------------------------------------------------------------


@pytest.mark.parametrize("bad", ["raises", "nan"])
def test_a_reward_layer_that_fails_in_score_is_one_line_naming_the_plugin(tmp_path, monkeypatch, bad):
    from semx.protocols import LayerOutput
    from semx.rewards.semantic import SemanticLayer

    calls = {"n": 0}
    real = SemanticLayer.score

    def score(self, step):
        calls["n"] += 1
        if calls["n"] == 30:
            if bad == "raises":
                raise ZeroDivisionError("division by zero")
            return LayerOutput(float("nan"))
        return real(self, step)

    monkeypatch.setattr(SemanticLayer, "score", score)
    result, run = cli_train(tmp_path, spec_dict())
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    origin = "semx 0.1.0 [semx.reward_layers] semantic = semx.rewards.semantic:SemanticLayer"
    expected = ("raised in score(): ZeroDivisionError: division by zero" if bad == "raises"
                else "returned a reward term of nan from score()")
    assert lines[0] == f"reward layer 'semantic' (plugin {origin}) {expected}"
    assert meta(run)["status"] == "failed" and meta(run)["error"] == "PluginError"


# -- 4. layer metrics reach metrics.jsonl and TensorBoard ----------------------------------


def test_layer_metrics_reach_metrics_jsonl_and_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    data = spec_dict(steps=60, layers=[{"name": "geometric", "params": {"detector": "fast"}}, {"name": "semantic"}],
                     weights={"geometric": 1.0, "semantic": 1.0}, tensorboard=True)
    result, run = cli_train(tmp_path, data)
    assert result.exit_code == 0, result.output
    episodes = [r for r in records(run) if r["type"] == "episode"]
    assert len(episodes) == 3
    for ep in episodes:
        layers = ep["layers"]
        # per-step metrics summed over the episode; the mean is over the steps that reported them
        assert layers["semantic/query"]["sum"] == ep["vlm_queries"]
        assert layers["semantic/query"]["mean"] == pytest.approx(ep["vlm_queries"] / ep["length"])
        assert layers["geometric/new"]["sum"] >= 0 and "geometric/keypoints" in layers
        if ep["vlm_queries"]:
            assert "semantic/score" in layers and -1.0 <= layers["semantic/score"]["mean"] <= 1.0
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"layers/semantic/query/sum", "layers/semantic/query/mean", "layers/geometric/new/sum"} <= tags
    values = [e.value for e in acc.Scalars("layers/semantic/query/sum")]
    assert values == pytest.approx([ep["layers"]["semantic/query"]["sum"] for ep in episodes])
