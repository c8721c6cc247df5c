"""The import rule: ``slimebot.results`` reads logs without the game, the trainer or the orchestrator
(``slimebot.runlog`` is the floor it stands on), and the game itself needs no gymnasium.

Each check runs in a fresh interpreter whose first act is to install a finder that refuses
the forbidden packages, so that an import anywhere below (at module level or inside a
function run at import) fails as it would on a machine without them.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCKER = textwrap.dedent("""
    import importlib.abc, sys

    class Blocked(importlib.abc.MetaPathFinder):
        def __init__(self, names):
            self.names = names

        def find_spec(self, name, path=None, target=None):
            if name in self.names or name.startswith(tuple(n + "." for n in self.names)):
                raise ImportError(f"{name} is blocked in this test")
            return None
""")


def run_blocked(blocked: set[str], code: str) -> subprocess.CompletedProcess:
    script = BLOCKER + f"sys.meta_path.insert(0, Blocked({sorted(blocked)!r}))\n" + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


def test_results_imports_none_of_envs_agents_orchestrator_or_torch():
    done = run_blocked({"slimebot.envs", "slimebot.agents", "slimebot.orchestrator", "torch", "gymnasium"}, """
        import importlib, pkgutil
        import slimebot.results
        names = [m.name for m in pkgutil.walk_packages(slimebot.results.__path__, "slimebot.results.")]
        for name in names:
            importlib.import_module(name)
        print(len(names))
    """)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) >= 20  # every module of results/, not an empty walk


def test_the_game_needs_no_gymnasium():
    done = run_blocked({"gymnasium"}, """
        import sys
        import slimebot.envs.actions, slimebot.envs.core, slimebot.envs.curriculum
        from slimebot.envs.core import GameConfig, SlimeVolleyCore
        from slimebot.envs.curriculum import DepthCurriculum
        core = SlimeVolleyCore(2, GameConfig(mode="2v2"), DepthCurriculum(init_depth=3.0), seed=0)
        print(core.reset().shape)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(2, 4, 30)"


def test_the_gym_id_is_registered_when_gymnasium_comes_after_the_game():
    done = run_blocked(set(), """
        import sys
        import slimebot.envs.core
        assert "gymnasium" not in sys.modules  # the game alone imports no gymnasium
        import gymnasium as gym
        env = gym.make("SlimebotVolley-v0")
        again = gym.make("slimebot:SlimebotVolley-v0")
        print(env.reset(seed=0)[0].shape, again.spec.id)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(18,) SlimebotVolley-v0"
