"""The learner seam: stable-baselines3 is reached from ``agents/learners.py`` (and its two parts) only.

The trainer's other modules speak to a learner through :class:`slimebot.agents.learners.Learner`;
replays and ``load_job_model`` play and load SB3's model files with SB3 themselves
(``docs/design.md``, "The learner seam", names them).
"""

from __future__ import annotations

import ast
from pathlib import Path

AGENTS = Path(__file__).resolve().parent.parent / "agents"
# The seam and its parts (SB3's update and forward pass rewritten, in torch and compiled), then
# replays and load_job_model.
SEAM = {"learners.py", "fast_ppo.py", "fast_policy.py", "kernels/networks.py", "kernels/update.py"}
MODEL_READERS = {"jobmodel.py", "replay/models.py", "replay/bench.py"}


def _sb3_importers() -> set[str]:
    found = set()
    for path in AGENTS.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom)
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            if any(name.split(".")[0] == "stable_baselines3" for name in names):
                found.add(str(path.relative_to(AGENTS)))
    return found


def test_only_the_seam_and_the_model_readers_import_stable_baselines3():
    assert _sb3_importers() == SEAM | MODEL_READERS


def test_the_trainer_reaches_no_learner_s_sb3_model():
    """No ``learner.ppo`` (nor ``l.ppo``) outside the seam: the job, the rollout and the others call the protocol
    (``config.ppo`` and a ``JobConfig``'s own ``self.ppo`` are the ``[ppo]`` table)."""
    reached = []
    for path in AGENTS.rglob("*.py"):
        if str(path.relative_to(AGENTS)) in SEAM:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr == "ppo" and isinstance(node.value, ast.Name) \
                    and node.value.id not in ("config", "self"):  # a JobConfig's [ppo] settings
                reached.append(f"{path.relative_to(AGENTS)}:{node.lineno}")
    assert not reached, reached


def test_a_fresh_learner_is_a_learner_and_its_frozen_copy_draws_nothing():
    import torch

    from slimebot.agents.config import JobConfig
    from slimebot.agents.learners import Learner, make_learners

    torch.manual_seed(0)
    (learner,) = make_learners(JobConfig.from_dict({"name": "t", "ppo": {"preset": "fast"}}), obs_dim=18)
    members = {name for name in vars(Learner) if not name.startswith("_")} | set(Learner.__annotations__)
    assert {"act", "train", "frozen_policy", "get_state", "name"} <= members
    assert all(hasattr(learner, name) for name in members)
    state = torch.get_rng_state()
    frozen = learner.frozen_policy()
    assert torch.equal(torch.get_rng_state(), state)
    assert all(torch.equal(a, b) for a, b in zip(frozen.state_dict().values(), learner.policy.state_dict().values()))
    assert not any(p.requires_grad for p in frozen.parameters())


TINY_JOB = """
mode = "1v1"
total_steps = 8192
checkpoint_every = 4096
[env]
n_games = 16
[curriculum]
delta = 50.0
eval_every = 4096
eval_episodes = 2
[selfplay]
champion_threshold = -9.0
[ppo]
preset = "parallel"
n_steps = 128
batch_size = 256
"""


def test_a_job_s_process_never_imports_torch_dynamo(tmp_path):
    """A tiny job from its first PPO to its final model (updates, champions, evaluations,
    checkpoints), in a process of its own: ``torch._dynamo``, about 2 s of CPU at every
    worker's start, stays unimported (``learners._leave_dynamo_unimported``)."""
    import subprocess
    import sys

    job = tmp_path / "job.toml"
    job.write_text(TINY_JOB)
    code = ("import sys\nfrom slimebot.orchestrator.cli import main\n"
            f"code = main(['train', {str(job)!r}, '--out', {str(tmp_path / 'out')!r}, '--quiet'])\n"
            "print('exit', code, 'dynamo', 'torch._dynamo' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.splitlines()[-1] == "exit 0 dynamo False", done.stdout[-2000:]
    assert (tmp_path / "out" / "final" / "learner.zip").exists()
