"""Env worker processes: the pipelined collector through all phases, resume, Ctrl-C; make_vec for SB3."""

import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import semx.env  # noqa: F401  (registers semx/Explore-v0)
from semx.training import checkpoints as ckpt
from semx.envpool import resolve_workers, to_sb3
from semx.spec import spec_from_mapping
from semx.training.events import Callback

from tests.helpers.trainer import run_trainer
from tests.helpers.specs import boxes_scene, tiny_env

torch.set_num_threads(1)

SPEC = {
    "seed": 5,
    "scene": boxes_scene(scenes=None, renderer=None),
    "env": tiny_env(max_steps=25),
    "reward": {"layers": [{"name": "geometric", "params": {"detector": "fast"}}, {"name": "objects"},
                          {"name": "semantic"}]},
    "agent": {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "learning_starts": 30,
              "buffer_size": 2000, "torch_threads": 1},
    "curriculum": [
        {"name": "geometric", "weights": {"geometric": 1.0}, "steps": 120},
        {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": 120},
        {"name": "semantic", "weights": {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}, "steps": 120},
    ],
    "train": {"checkpoint_every": 40, "keep_checkpoints": 2, "log_every": 40, "env_workers": 2},
}
SEMX = [sys.executable, "-m", "semx"]


class Steps(Callback):
    def __init__(self):
        self.updates = 0
        self.episodes = []

    def on_step(self, trainer, event):
        self.updates += event.losses is not None
        if event.result.episode:
            self.episodes.append((event.result.episode.index, event.result.episode.length))
        return True


def train(workers, **agent):
    data = {**SPEC, "agent": {**SPEC["agent"], **agent}, "train": {**SPEC["train"], "env_workers": workers}}
    rec = Steps()
    trainer, result = run_trainer(spec_from_mapping(data), rec)
    return trainer, result, rec


@pytest.fixture(scope="module")
def two_workers():
    return train(2)


def test_two_workers_run_every_phase_with_one_update_per_step(two_workers):
    trainer, result, rec = two_workers
    assert result.completed and result.global_step == 360 and len(trainer.buffer) == 360
    assert rec.updates == 360 - 30 + 1  # one update per env step from learning_starts on, as in-process
    assert not any(p.is_alive() for p in trainer.pool._procs)  # close() ended the workers


def test_two_workers_interleave_episodes_without_mixing_them(two_workers):
    trainer, _, _ = two_workers
    b = trainer.buffer
    n = len(b)
    # every transition keeps its own next observation; worker k % 2 played step k, so a
    # transition that did not end its episode leads to the observation stored two slots later
    assert (b.final_slot[:n] >= 0).all()
    nxt = b.final_obs[b.final_slot[:n]]
    ends = {e for e in range(n) if b.terminated[e]}
    episode_ends = np.zeros(n, dtype=bool)
    for k in range(n - 2):
        same = np.array_equal(nxt[k], b.obs[k + 2])
        episode_ends[k] = not same
    # 25-step episodes per worker and phase cuts: most transitions continue into k + 2
    assert episode_ends[: n - 2].mean() < 0.1 and not ends


def test_same_seed_and_worker_count_give_the_same_run(two_workers):
    first, _, rec1 = two_workers
    second, _, rec2 = train(2)
    assert rec1.episodes == rec2.episodes
    assert np.array_equal(first.buffer.actions, second.buffer.actions)
    for k, v in first.agent.actor.state_dict().items():
        assert torch.equal(v, second.agent.actor.state_dict()[k]), k


def test_env_workers_auto_fits_the_cores():
    assert resolve_workers("auto", cpus=2) == 4 and resolve_workers("auto", cpus=1) == 3
    assert resolve_workers("auto", cpus=8) == 10 and resolve_workers("auto", cpus=64) == 16
    assert resolve_workers(0) == 0


def test_two_workers_stop_on_ctrl_c_and_resume_to_the_end(tmp_path):
    spec_path = tmp_path / "tiny.yaml"
    spec_path.write_text(yaml.safe_dump(SPEC))
    proc = subprocess.Popen([*SEMX, "train", str(spec_path), "--name", "w2", "--output-dir", "out", "--quiet"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run = tmp_path / "out" / "w2"
    deadline = time.monotonic() + 900  # generous: a loaded machine starts workers slowly
    while not (run / "checkpoints" / "phase-1.pt").exists():  # phase 1 ends at step 120
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 130, err
    data, _ = ckpt.load_latest(run / "checkpoints")
    c = data["counters"]
    assert c["phase_index"] >= 1 and c["global_step"] < 360 and data["buffer"]["size"] == c["global_step"]

    done = subprocess.run([*SEMX, "train", "--resume", str(run), "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    final, _ = ckpt.load_latest(run / "checkpoints")
    fc = final["counters"]
    assert (fc["phase_index"], fc["phase_step"], fc["global_step"]) == (3, 0, 360)
    assert final["buffer"]["size"] == 360
    k = c["global_step"]
    assert torch.equal(final["buffer"]["actions"][:k], data["buffer"]["actions"][:k])
    assert sorted(ckpt.phase_checkpoints(run / "checkpoints")) == [1, 2, 3]


def test_sb3_ppo_trains_on_make_vec_async():
    from stable_baselines3 import PPO

    spec = {"seed": 3, "scene": boxes_scene(scenes=None, renderer=None), "env": tiny_env()}
    venv = gym.make_vec("semx/Explore-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}, spec=spec)
    assert isinstance(venv, gym.vector.AsyncVectorEnv)
    env = to_sb3(venv, seed=0)
    try:
        obs = env.reset()
        assert obs.shape == (2, 16) and not np.array_equal(obs[0], obs[1])  # two different episodes
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [32, 32]})
        model.learn(256)
        assert model.num_timesteps >= 256
    finally:
        env.close()


def test_to_sb3_refuses_a_next_step_autoreset_vector_env():
    from semx.errors import SemxError

    spec = {"scene": boxes_scene(scenes=None, renderer=None), "env": {"width": 32, "height": 24, "state_size": 8}}
    venv = gym.make_vec("semx/Explore-v0", num_envs=1, vectorization_mode="sync", spec=spec)
    try:
        with pytest.raises(SemxError, match="SAME_STEP"):
            to_sb3(venv)
    finally:
        venv.close()


def _report_sigint(conn):
    import signal

    conn.send(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)


def test_a_worker_is_born_ignoring_sigint_and_the_parent_keeps_its_handler():
    # a blocked mask does not survive multiprocessing's spawn; an ignored SIGINT does, so a
    # Ctrl-C while a worker still imports cannot print a traceback from it
    import multiprocessing as mp
    import signal

    from semx.envpool import start_ignoring_sigint

    ctx = mp.get_context("spawn")
    mine, theirs = ctx.Pipe()
    before = signal.getsignal(signal.SIGINT)
    proc = ctx.Process(target=_report_sigint, args=(theirs,))
    start_ignoring_sigint(proc)
    try:
        assert mine.recv() is True
    finally:
        proc.join(30)
    assert signal.getsignal(signal.SIGINT) is before
