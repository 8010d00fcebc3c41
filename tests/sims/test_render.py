"""Episodes you can watch: gymnasium's rgb_array rendering, its render wrappers, and animations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RecordVideo, RenderCollection

import sims  # registers the environments
from sims import RobotEnvironment, generate_robot_episode
from sims.dwa import DwaExpert
from sims.render import render_frame, write_animation, write_frames
from sims.simulator import SimulatorConfig, run_episode


@pytest.mark.parametrize("env_id", sorted(sims.ENVIRONMENT_IDS))
def test_the_checker_passes_with_rgb_array_rendering(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)  # the render check included
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8 and frame.std() > 0


@pytest.mark.parametrize("env_id", ["dcil/RobotNavigation-v0", "dcil/Driving-v0"])
def test_record_video_writes_an_mp4(tmp_path, env_id):
    """gymnasium's RecordVideo (moviepy, a test dependency) records an episode from rgb_array frames."""
    env = RecordVideo(gym.make(env_id, render_mode="rgb_array"), str(tmp_path), episode_trigger=lambda _: True,
                      disable_logger=True)
    env.reset(seed=3)
    for _ in range(8):
        env.step(np.asarray(env.action_space.high, np.float32) * 0.3)
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_render_collection_frames_become_a_gif(tmp_path):
    """gymnasium's RenderCollection wrapper collects the frames, and sims.render writes them as a
    GIF without moviepy or ffmpeg."""
    env = RenderCollection(gym.make("dcil/RobotNavigation-v0", render_mode="rgb_array"))
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.array([0.2, 0.1], dtype=np.float32))
    frames = env.render()
    assert len(frames) == 6  # the reset and every step
    path = write_frames(frames, tmp_path / "robot.gif")
    assert path.stat().st_size > 1000 and path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_a_closed_loop_record_is_animated(tmp_path):
    env = RobotEnvironment(generate_robot_episode(2))
    record = run_episode(env, DwaExpert(), SimulatorConfig(max_steps=12))
    path = write_animation(env, record, tmp_path / "episode.gif")
    assert path.read_bytes()[:3] == b"GIF"
    with pytest.raises(ValueError, match="must end in"):
        write_animation(env, record, tmp_path / "episode.avi")
    assert render_frame(env, env.initial_state()).shape == (400, 400, 3)
