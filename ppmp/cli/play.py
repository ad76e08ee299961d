"""``ppmp play``: a run's final policy, greedy, on its env; returns printed, optionally a video."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import add_store_options, existing_store, one_torch_thread, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help=COMMANDS["play"].help,
                       description="Rebuild the agent of a tracked run from its logged config, load its "
                                   "checkpoint.pt and play greedy episodes (no noise, no feedback) on the run's "
                                   "env, with its episode cap. Prints each episode's return.")
    p.add_argument("run_id", metavar="RUN_ID", help="an MLflow run id (ppmp run prints it; the UI shows it)")
    p.add_argument("--episodes", type=positive_int, default=3, help="greedy episodes (default: 3)")
    p.add_argument("--seed", type=int, default=0,
                   help="episode i starts from env.reset(seed=SEED+i) (default: 0)")
    p.add_argument("--video", type=Path, default=None, metavar="FILE",
                   help="write the episodes as a video: FILE.mp4 or FILE.gif")
    p.add_argument("--log", action="store_true",
                   help="attach the video to the run (artifact videos/FILE; without --video: play-seedSEED.mp4)")
    add_store_options(p, None)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from harness.checkpoint import rebuild_agent  # startup time: `ppmp play --help` loads no torch or gymnasium
    from harness.envs import make_env
    from harness.tools.play import log_video, play, run_checkpoint
    from harness.tools.video import VideoWriter, check_video_path
    from harness.tracking import get_client

    if args.video is not None:
        check_video_path(args.video)
    uri = existing_store(args.tracking_uri, "name the store the run is in with --tracking-uri")
    one_torch_thread()
    # Frames are drawn offscreen (rgb_array) and no window opens: SDL needs no display (and, without
    # one, would print a line about XDG_RUNTIME_DIR).
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    client = get_client(uri)
    ckpt = run_checkpoint(client, args.run_id, uri)
    seeds = [args.seed + i for i in range(args.episodes)]
    with tempfile.TemporaryDirectory() as tmp:
        video = args.video
        if video is None and args.log:
            video = Path(tmp) / f"play-seed{args.seed}.mp4"
        env = make_env(ckpt.env_id, render_mode="rgb_array" if video is not None else None,
                       max_episode_steps=ckpt.max_episode_steps, env_kwargs=ckpt.env_kwargs)
        try:
            agent = rebuild_agent(ckpt, env.observation_space, env.action_space, seed=args.seed)
            if video is None:
                returns = play(agent, env, seeds, ckpt.max_episode_steps)
            else:
                with VideoWriter(video, env.metadata.get("render_fps", 30)) as writer:
                    returns = play(agent, env, seeds, ckpt.max_episode_steps, on_frame=writer.append)
        finally:
            env.close()
        print(f"played {ckpt.agent} on {ckpt.env_id} from {ckpt.source}: {len(seeds)} greedy episodes "
              f"(no noise, no teacher), reset seeds {seeds[0]}..{seeds[-1]}", file=sys.stderr)
        for s, ret in zip(seeds, returns, strict=True):
            print(f"episode reset seed {s}: return {ret:.2f}")
        print(f"mean return over {len(returns)} episodes: {sum(returns) / len(returns):.2f}")
        err = sys.stderr
        if args.video is not None:
            print(f"video: {args.video} ({writer.frames} frames)", file=err)
        if args.log:
            artifact = log_video(client, args.run_id, video)
            print(f"logged on run {args.run_id} as {artifact}", file=err)
    return 0
