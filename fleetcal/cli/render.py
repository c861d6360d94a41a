"""`fleetcal render SCENARIO [--out cell.png] [--gif episode.gif]`: pictures of a cell.

The cell runs ``--iteration`` iterations of episode ``--episode`` before the still is taken.
The arms follow the damped Gauss-Newton step their observation carries (work_cell_v0
indices 0-38), clipped to the trust region: a plain built-in calibrator, so the colours
(render_scene.py: green in tolerance, amber above, red when poses collided) change as it
converges. ``--gif`` also writes every iteration of the episode as an animation (imageio).
"""

from __future__ import annotations

import argparse
import ctypes.util
import os
from itertools import pairwise
from pathlib import Path

import numpy as np

from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import at_least, output_file
from fleetcal.cli.path_args import path_arg

GIF_WIDTH, FPS = 480, 4.0  # the animation's defaults


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("render", help="render a picture (and an animation) of a cell")
    p.add_argument("scenario", type=path_arg, help="scenario YAML file or shipped scenario name")
    p.add_argument(
        "--out", type=path_arg, default=Path("runs/render/cell.png"), help="PNG still (%(default)s)"
    )
    p.add_argument("--iteration", type=int, default=0, help="iterations to run before the still")
    p.add_argument("--episode", type=int, default=0, help="episode (seed) to show (0)")
    p.add_argument("--width", type=int, default=960, help="still width in pixels (960)")
    p.add_argument("--height", type=int, default=640, help="still height in pixels (640)")
    p.add_argument("--gif", type=path_arg, default=None, help="also write the episode as a GIF")
    p.add_argument(
        "--gif-width", type=int, help=f"animation width in pixels, with --gif ({GIF_WIDTH})"
    )
    p.add_argument("--fps", type=float, help=f"animation frames per second, with --gif ({FPS:g})")
    p.set_defaults(func=render_command)


GL_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa", "glfw": "glfw"}
GL_PACKAGES = {"egl": "libegl1", "osmesa": "libosmesa6", "glfw": "libglfw3"}


def gl_problem(backend: str) -> str | None:
    """Why offscreen GL cannot start under MUJOCO_GL=backend (None: it can, as far as the
    libraries show): checked before any context exists, which leaves tracebacks at exit."""
    if backend not in GL_LIBRARIES:
        return f"{backend!r} is not a GL backend; set MUJOCO_GL to egl, osmesa or glfw"
    if ctypes.util.find_library(GL_LIBRARIES[backend]) is None:
        return (
            f"{backend} needs lib{GL_LIBRARIES[backend]}, not found on this machine (Debian: "
            f"apt-get install {GL_PACKAGES[backend]}); or set MUJOCO_GL to another backend"
        )
    return None


def _check(args: argparse.Namespace, horizon: int) -> None:
    for name in ("gif_width", "fps"):
        if getattr(args, name) is not None and args.gif is None:
            raise ConfigError(None, f"--{name.replace('_', '-')}", "applies to --gif only")
    args.gif_width = GIF_WIDTH if args.gif_width is None else args.gif_width
    args.fps = FPS if args.fps is None else args.fps
    if not 0 <= args.iteration <= horizon:
        raise ConfigError(None, "--iteration", f"must be in 0..{horizon} (got {args.iteration})")
    if args.out.suffix.lower() != ".png":
        raise ConfigError(None, "--out", f"must end in .png (got {args.out})")
    if args.gif is not None and args.gif.suffix.lower() != ".gif":
        raise ConfigError(None, "--gif", f"must end in .gif (got {args.gif})")
    for name in ("width", "height", "gif_width"):
        if not 16 <= getattr(args, name) <= 4096:
            raise ConfigError(None, f"--{name.replace('_', '-')}", "must be in 16..4096 pixels")
    if not 0 < args.fps <= 60:
        raise ConfigError(None, "--fps", f"must be in (0, 60] (got {args.fps})")
    output_file(args.out, "--out")  # last: a refused option leaves no folder behind
    if args.gif is not None:
        output_file(args.gif, "--gif")


def gauss_newton_actions(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The observed GN step (already divided by the trust region), clipped to [-1, 1]."""
    return {a: np.clip(o[:P_MAX], -1.0, 1.0).astype(np.float32) for a, o in obs.items()}


MAX_SEED = 2**32 - 1


def render_command(args: argparse.Namespace) -> int:
    at_least(args.episode, "--episode", 0)
    if args.episode > MAX_SEED:  # the env's reset seed is the episode
        raise ConfigError(None, "--episode", f"must be <= {MAX_SEED} (got {args.episode})")
    why = gl_problem(os.environ.get("MUJOCO_GL", "egl"))  # (render_scene's default)
    if why is not None:
        raise ConfigError(None, "MUJOCO_GL", why)
    import imageio.v3 as iio

    from fleetcal.cells.render_scene import cell_frame, renderer_for
    from fleetcal.cells.scenario_loader import load_scenario
    from fleetcal.cells.work_cell_v0 import WorkCellEnv

    loaded = load_scenario(args.scenario)
    env = WorkCellEnv(loaded, episode=args.episode)
    _check(args, env.cell.horizon)
    still = renderer_for(loaded, args.width, args.height)
    gif_h = max(16, round(args.gif_width * args.height / args.width))
    small = renderer_for(loaded, args.gif_width, gif_h) if args.gif else None
    obs, _ = env.reset(seed=args.episode)
    frames = []
    horizon = env.cell.horizon if args.gif else args.iteration
    for k in range(horizon + 1):
        if k == args.iteration:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            iio.imwrite(args.out, cell_frame(still, env.cell))
            print(f"still: {args.out} (iteration {k}, e_rms_mm {_fmt(env.cell.e_rms_mm)})")
        if small is not None:
            frames.append(cell_frame(small, env.cell))
        if k < horizon:
            obs, *_ = env.step(gauss_newton_actions(obs))
    if args.gif is not None:
        args.gif.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(args.gif, np.stack(frames), duration=1000.0 / args.fps, loop=0)
        print(f"animation: {args.gif} ({_frames_said(frames)})")
    return 0


def _frames_said(frames: list[np.ndarray]) -> str:
    """How many frames the GIF holds: the GIF writer merges a picture equal to the one
    before it into that frame (a longer one), so the file can hold fewer than iterations."""
    kept = 1 + sum(not np.array_equal(a, b) for a, b in pairwise(frames))
    if kept == len(frames):
        return f"{kept} frames"
    return f"{kept} frames for {len(frames)} iterations: equal pictures in a row share a frame"


def _fmt(e: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.asarray(e, float)) + "]"
