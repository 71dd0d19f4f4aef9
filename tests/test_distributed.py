"""Data-parallel PPO on this CPU (gloo, two processes, the point-mass env): a sharded update equals
the one-process update over both shards; a two-process `train` under torchrun writes one run
directory from rank 0; a killed rank is named and leaves the last checkpoint good; resuming after
the kill equals the uninterrupted run; another world size is refused.

The ranks are this file run as a script (`python tests/test_distributed.py update|train ...`), by
torchrun or by `launch` below (the torchrun variables set by hand, one subprocess per rank).
"""

import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from taichi_insect.errors import DataFileError
from taichi_insect.rl.ppo import distributed
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.trainer import Trainer

HERE = Path(__file__).resolve()
UPDATE_PPO = PPOConfig(seed=7, total_timesteps=10_000, num_steps=16, num_minibatches=2, update_epochs=2,
                       lr_schedule="adaptive_kl", action_bound_coef=0.1)
TRAIN = ["train", "--task", "altitude", "--num-envs", "8", "--num-steps", "16", "--total-timesteps", "1024",
         "--seed", "3", "--ppo", "save_every=2", "--ppo", "num_minibatches=2", "--ppo", "update_epochs=2",
         "--no-progress", "--json"]  # 4 iterations of 2 ranks x 8 envs x 16 steps
CHILD_ENV = {"OMP_NUM_THREADS": "1", distributed.TIMEOUT_ENV: "60", distributed.GRACE_ENV: "1",
             distributed.CHECK_ENV: "1"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(tmp, args, world=2, env=None, timeout=300):
    """Run `world` ranks of this file by hand (torchrun's variables, no agent); [(rc, stdout, stderr)]."""
    port, procs = free_port(), []
    for r in range(world):
        e = {**os.environ, **CHILD_ENV, "RANK": str(r), "LOCAL_RANK": str(r), "WORLD_SIZE": str(world),
             "LOCAL_WORLD_SIZE": str(world), "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port),
             **(env or {})}
        out, err = open(tmp / f"rank{r}.out", "w+"), open(tmp / f"rank{r}.err", "w+")
        procs.append((subprocess.Popen([sys.executable, str(HERE), *args], env=e, stdout=out, stderr=err),
                      out, err))
    result = []
    for p, out, err in procs:
        p.wait(timeout=timeout)
        out.seek(0), err.seek(0)
        result.append((p.returncode, out.read(), err.read()))
    return result


def torchrun(args, nproc=2, timeout=300):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "1", "--nproc-per-node", str(nproc),
           "--master-addr", "127.0.0.1", "--master-port", str(free_port()), str(HERE), *args]
    return subprocess.run(cmd, env={**os.environ, **CHILD_ENV}, capture_output=True, text=True,
                          timeout=timeout)


def rows(run_dir):
    with open(Path(run_dir) / "scalars.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def flat_shard(ro, adv, ret, cols):
    """The update's flat batch of the sub-envs `cols` of a time-major rollout."""
    f = lambda x: x[:, cols].reshape((-1,) + x.shape[2:]).clone()  # noqa: E731
    return {"obs": {k: f(v) for k, v in ro["obs"].items()}, "actions": f(ro["actions"]),
            "logprobs": f(ro["logprobs"]), "values": f(ro["values"]), "advantages": f(adv), "returns": f(ret)}


# ---------------------------------------------------------------------------- (a) one update
def test_a_sharded_update_equals_the_one_process_update(tmp_path):
    ref = Trainer(tmp_path / "ref", UPDATE_PPO, {"task": "altitude", "num_envs": 16}, progress=False)
    init = {k: v.clone() for k, v in ref.model.state_dict().items()}
    ro = ref.rollout()
    adv, ret = ref.advantages(ro)
    shards = [flat_shard(ro, adv, ret, slice(0, 8)), flat_shard(ro, adv, ret, slice(8, 16))]
    torch.save({"model": init, "shards": shards}, tmp_path / "batch.pt")
    res = launch(tmp_path, ["update", str(tmp_path)])
    assert [rc for rc, _, _ in res] == [0, 0], res
    # one process over both shards, minibatch k = the k-th slice of each shard's shared permutation
    m = len(shards[0]["logprobs"])
    mbs, gen = m // UPDATE_PPO.num_minibatches, torch.Generator().manual_seed(UPDATE_PPO.seed)

    def joint_minibatches(B):
        perm = torch.randperm(m, generator=gen)
        return [torch.cat([perm[s:s + mbs], m + perm[s:s + mbs]]) for s in range(0, m, mbs)]

    ref.minibatches = joint_minibatches
    a, b = shards
    joint = {k: torch.cat([a[k], b[k]]) for k in a if k != "obs"}
    joint["obs"] = {k: torch.cat([a["obs"][k], b["obs"][k]]) for k in a["obs"]}
    stats = ref.update_batch(joint)
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1)]
    for k, v in ref.model.state_dict().items():
        torch.testing.assert_close(ranks[0]["model"][k], v, atol=1e-6, rtol=0, msg=k)
        assert torch.equal(ranks[0]["model"][k], ranks[1]["model"][k]), k  # identical on every rank
    assert sum(not torch.equal(v, init[k]) for k, v in ref.model.state_dict().items()) >= 5
    assert ranks[0]["lr"] == ranks[1]["lr"] == pytest.approx(ref.optimizer.param_groups[0]["lr"])
    for key in ("losses/value_loss", "losses/policy_loss", "losses/approx_kl", "losses/clipfrac",
                "losses/explained_variance", "losses/action_bound"):
        assert ranks[0]["stats"][key] == pytest.approx(stats[key], rel=1e-5, abs=1e-7), key
    assert ranks[0]["desync_caught"] and ranks[1]["desync_caught"]  # the TAICHI_INSECT_DDP_CHECK check


# ---------------------------------------------------------------------------- (b), (c) train
@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run = tmp_path_factory.mktemp("ddp") / "full"
    proc = torchrun(TRAIN + ["--run-dir", str(run)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run, proc


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ddp_kill")
    res = launch(tmp, TRAIN + ["--run-dir", str(tmp / "run")], env={"TEST_DIE_RANK": "1", "TEST_DIE_AT": "3"})
    return tmp / "run", res


def test_b_two_process_train_writes_one_run_dir_from_rank_0(uninterrupted):
    run, proc = uninterrupted
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(lines) == 1 and lines[0]["iteration"] == lines[0]["num_iterations"] == 4  # rank 0 alone
    assert lines[0]["global_step"] == 4 * 2 * 8 * 16
    files = sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file() and "tb" not in p.parts)
    assert files == [".lock", "checkpoints/latest.pt", "config.json", "scalars.csv"]  # rank 0's lock alone
    assert json.loads((run / "config.json").read_text())["world_size"] == 2
    assert [int(r["global_step"]) for r in rows(run)] == [256, 512, 768, 1024]
    data = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert data["world_size"] == 2 and len(data["shards"]) == 2
    assert torch.equal(data["shards"][0]["env_state"]["seeds"], torch.arange(8) + 3)  # seed + r * num_envs
    assert torch.equal(data["shards"][1]["env_state"]["seeds"], torch.arange(8) + 11)
    assert torch.equal(data["env_state"]["seeds"], data["shards"][0]["env_state"]["seeds"])


def test_b_resume_with_another_world_size_is_refused(uninterrupted, capsys):
    run, _ = uninterrupted
    with pytest.raises(DataFileError, match=r"world size 2 .* cannot resume with world size 1"):
        Trainer.resume(run, progress=False)
    from taichi_insect.apps.cli import main

    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    assert "world size 2" in capsys.readouterr().err


def test_c_a_killed_rank_is_named_and_the_checkpoint_stays_good(killed):
    run, ((rc0, _, err0), (rc1, _, _)) = killed
    assert rc1 == -9 and rc0 == 3, err0[-3000:]
    assert "rank 0 of 2: lost contact with rank 1 (its process ended)" in err0
    assert f"--resume {run}" in err0
    data = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)  # the iteration-2 save, whole
    assert data["iteration"] == 2 and len(data["shards"]) == 2
    assert not list((run / "checkpoints").glob(".*tmp*"))


class DictStore:
    """The few calls `lost_contact` makes of the rendezvous store, on a dict."""

    def __init__(self):
        self.d = {}

    def set(self, k, v):
        self.d[k] = v.encode()

    def check(self, keys):
        return all(k in self.d for k in keys)

    def get(self, k):
        return self.d[k]


def test_a_rank_whose_end_shows_in_proc_only_after_its_sockets_closed_is_still_named_ended(monkeypatch):
    """The race the killed-rank test met under load: the peer's socket is closed (the collective
    fails) a moment before /proc shows the process ended, so the first look finds nobody ended."""
    store, looks = DictStore(), []

    def dead_here(_store, k):
        looks.append(k)
        return [1] if len(looks) >= 3 else []  # the third look sees rank 1 ended

    for name, value in (("_store", lambda: store), ("_dead_here", dead_here), ("rank", lambda: 0),
                        ("world_size", lambda: 2)):
        monkeypatch.setattr(distributed, name, value)
    monkeypatch.setenv(distributed.GRACE_ENV, "5")
    msg = str(distributed.lost_contact(RuntimeError("[x] Connection reset by peer. more"), "an all-reduce"))
    assert msg == "rank 0 of 2: lost contact with rank 1 (its process ended) during an all-reduce " \
                  "(Connection reset by peer)", msg
    assert len(looks) == 3  # it stopped looking as soon as every rank was accounted for


def test_a_survivor_slow_to_answer_is_not_blamed_beside_an_ended_rank(monkeypatch):
    """Three ranks: rank 2's process ended, rank 1 is alive but has not yet marked itself so
    within the grace; only rank 2 is named. A rank that answered and then exited is not lost."""
    store = DictStore()
    store.set(distributed._key("alive/3"), "1")  # answered, then its process ended

    for name, value in (("_store", lambda: store), ("_dead_here", lambda _s, k: [2, 3]),
                        ("rank", lambda: 0), ("world_size", lambda: 4)):
        monkeypatch.setattr(distributed, name, value)
    monkeypatch.setenv(distributed.GRACE_ENV, "0.2")
    msg = str(distributed.lost_contact(RuntimeError("Connection reset by peer"), "an all-reduce"))
    assert "lost contact with rank 2 (its process ended) during" in msg, msg


def test_b_resume_after_the_kill_equals_the_uninterrupted_run(killed, uninterrupted):
    run, _ = killed
    full, _ = uninterrupted
    proc = torchrun(["train", "--resume", str(run), "--no-progress", "--json"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["iteration"] == 4
    a = torch.load(full / "checkpoints" / "latest.pt", weights_only=True)
    b = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    for part in ("model", "normalizer", "reward_weights"):
        for k, v in a[part].items():
            assert torch.equal(v, b[part][k]), (part, k)
    for r in (0, 1):
        for k, v in a["shards"][r]["env_state"].items():
            assert torch.equal(v, b["shards"][r]["env_state"][k]), (r, k)
    for ra, rb in zip(rows(full), rows(run), strict=True):
        for key in ("global_step", "losses/value_loss", "charts/episodic_return", "weights/goal"):
            assert ra[key] == rb[key], (key, ra["iteration"])


def test_b_a_two_stage_preset_warm_starts_every_rank_from_the_first_stage(tmp_path):
    preset = tmp_path / "two.toml"
    preset.write_text('[env]\ntask = "altitude"\nnum_envs = 8\n[ppo]\ntotal_timesteps = 512\nnum_steps = 16\n'
                      '[[stages]]\nname = "a"\n[[stages]]\nname = "b"\nwarm_start = { log_std = -3.0 }\n')
    proc = torchrun(["train", "--preset", str(preset), "--run-dir", str(tmp_path / "run"), "--no-progress",
                     "--json"])  # stage b's ranks read stage a's checkpoint only once rank 0 wrote it
    assert proc.returncode == 0, proc.stderr[-3000:]
    b = torch.load(tmp_path / "run" / "2_b" / "checkpoints" / "latest.pt", weights_only=True)
    assert b["warm_started_from"].endswith("1_a/checkpoints/latest.pt") and b["world_size"] == 2


def test_two_processes_learn_the_altitude_task_as_well_as_one_with_the_same_envs(tmp_path):
    """The learning smoke test (test_ppo_learning.py) as 2 ranks x 16 envs against 1 x 32: the same
    batch per iteration and the same budget; both clear the one-process test's bar."""
    from point_mass import PointMassAltitudeEnv  # noqa: F401  (registers "altitude" here too)

    from taichi_insect.rl.eval.evaluate import evaluate

    common = ["train", "--task", "altitude", "--num-steps", "32", "--total-timesteps", "24576", "--seed", "1",
              "--ppo", "learning_rate=3e-3", "--ppo", "save_every=1000", "--no-progress", "--json"]
    proc = torchrun(common + ["--num-envs", "16", "--run-dir", str(tmp_path / "two")], timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    one = Trainer(tmp_path / "one", PPOConfig(seed=1, total_timesteps=24_576, num_steps=32,
                                              learning_rate=3e-3,
                                              save_every=1000), {"task": "altitude", "num_envs": 32},
                  progress=False)
    one.train()
    two_ev, one_ev = (evaluate(tmp_path / name, episodes=64) for name in ("two", "one"))
    assert json.loads(proc.stdout.strip().splitlines()[-1])["global_step"] == one.global_step == 24_576
    assert two_ev["success_rate"] >= 0.8 and one_ev["success_rate"] >= 0.8, (two_ev, one_ev)
    assert two_ev["mean_return"] >= 0.9 * one_ev["mean_return"], (two_ev["mean_return"],
                                                                  one_ev["mean_return"])


# ---------------------------------------------------------------------------- the ranks
def _update_rank(workdir: Path):
    """(a): one rank's update_batch on its shard; then the parameter check must catch a drift."""
    data = torch.load(workdir / "batch.pt", weights_only=True)
    tr = Trainer(workdir / "run", UPDATE_PPO, {"task": "altitude", "num_envs": 8}, progress=False)
    tr.model.load_state_dict(data["model"])
    stats = tr.update_batch(data["shards"][tr.rank])
    out = {"model": {k: v.clone() for k, v in tr.model.state_dict().items()}, "stats": stats,
           "lr": tr.optimizer.param_groups[0]["lr"]}
    distributed.check_in_sync(tr.model, where="after the update")
    if tr.rank == 1:
        with torch.no_grad():
            tr.model.actor_logstd.add_(1e-6)
    try:
        distributed.check_in_sync(tr.model, where="after a drift")
        out["desync_caught"] = False
    except RuntimeError as exc:
        out["desync_caught"] = "rank(s) 1 differ from rank 0's after a drift" in str(exc)
    torch.save(out, workdir / f"rank{tr.rank}.pt")


def _train_rank(argv):
    """(b), (c): the CLI, with the point-mass env registered; TEST_DIE_RANK dies by SIGKILL in
    iteration TEST_DIE_AT's update."""
    import signal

    import point_mass  # noqa: F401  (registers "altitude")

    from taichi_insect.apps.cli import main

    if "TEST_DIE_RANK" in os.environ:
        real, rank, at = Trainer.update, int(os.environ["TEST_DIE_RANK"]), int(os.environ["TEST_DIE_AT"])

        def dying(self, ro):
            if (self.rank, self.iteration) == (rank, at):
                os.kill(os.getpid(), signal.SIGKILL)
            return real(self, ro)

        Trainer.update = dying
    return main(argv)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    if sys.argv[1] == "update":
        import point_mass  # noqa: F401

        _update_rank(Path(sys.argv[2]))
    else:
        sys.exit(_train_rank(sys.argv[1:]))
