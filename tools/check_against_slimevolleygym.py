"""Cross-check the depth-0 physics of envs/core.py against the reference slimevolleygym.

At depth 0 the Slimebot game is the 2D slime volleyball of slimevolleygym (Ha, 2020) in
3D coordinates, shifted down by its ground height 1.5. This script plays the same random
buttons in both, point after point, from the same serve, and prints the largest position
difference seen and whether every point ended at the same step for the same side.

    pip download --no-deps -d /tmp/svg slimevolleygym==0.1.0
    python tools/check_against_slimevolleygym.py /tmp/svg/slimevolleygym-0.1.0-py3-none-any.whl

The reference imports gym and cv2 at module level without using them for its Game class;
they are stubbed here so that nothing but numpy is needed.
"""

from __future__ import annotations

import sys
import types
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from slimebot.envs.core import SlimeVolleyCore, GameConfig  # noqa: E402

REF_GROUND = 1.5  # slimevolleygym's REF_U: its floor height


def load_reference(wheel: Path):
    target = Path("/tmp/slimevolleygym-reference")
    zipfile.ZipFile(wheel).extractall(target)
    gym = types.ModuleType("gym")
    gym.Env = gym.RewardWrapper = gym.Wrapper = gym.ObservationWrapper = object
    registration = types.ModuleType("gym.envs.registration")
    registration.register = lambda **kwargs: None
    stubs = {"gym": gym, "gym.spaces": types.ModuleType("gym.spaces"), "gym.utils": types.ModuleType("gym.utils"),
             "gym.utils.seeding": types.ModuleType("gym.utils.seeding"), "gym.envs": types.ModuleType("gym.envs"),
             "gym.envs.registration": registration, "cv2": types.ModuleType("cv2")}
    sys.modules.update(stubs)
    sys.path.insert(0, str(target))
    import slimevolleygym.slimevolley as reference
    return reference


def main(wheel: str, points: int = 300) -> int:
    ref = load_reference(Path(wheel))
    rng = np.random.default_rng(0)
    worst, same_outcome, with_contact = 0.0, 0, 0
    for trial in range(points):
        game = ref.Game(np_random=np.random.RandomState(trial))
        core = SlimeVolleyCore(1, GameConfig(mode="1v1"), seed=trial)
        core.pos[0, :, 1] = 0.0  # the reference's players start on its floor
        core.ball_pos[0] = (game.ball.x, game.ball.y - REF_GROUND, 0.0)
        core.ball_vel[0] = (game.ball.vx, game.ball.vy, 0.0)
        for _ in range(3000):
            buttons = rng.integers(0, 2, (2, 3))  # forward, backward, jump: no z at depth 0
            game.agent_right.setAction(buttons[0])
            game.agent_left.setAction(buttons[1])
            result = game.step()
            ours = np.zeros((1, 2, 5), np.int8)
            ours[0, :, :3] = buttons
            _, reward, _, _ = core.step(ours)
            if result != 0:
                same_outcome += int(reward[0, 0] == result)
                break
            theirs = np.array([[game.agent_right.x, game.agent_right.y], [game.agent_left.x, game.agent_left.y],
                               [game.ball.x, game.ball.y]]) - [0.0, REF_GROUND]
            mine = np.array([core.pos[0, 0, :2], core.pos[0, 1, :2], core.ball_pos[0, :2]])
            worst = max(worst, float(np.abs(theirs - mine).max()))
        with_contact += int(core.ep_contacts.sum() > 0)
    print(f"points played: {points}; with a ball contact: {with_contact}")
    print(f"same winner at the same step: {same_outcome}/{points}")
    print(f"largest position difference: {worst:.3g}")
    return 0 if same_outcome == points else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
