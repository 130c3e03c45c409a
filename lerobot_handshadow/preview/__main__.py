"""``python -m lerobot_handshadow.preview``: the three-panel preview MP4 of a recording or an episode."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

logger = logging.getLogger("lerobot_handshadow.preview")

EPILOG = """\
examples:
  # an episode of a converted dataset (overlays from its meta/handshadow/ files when present)
  python -m lerobot_handshadow.preview --repo-id user/pick_cube --root data/pick_cube --episode 0 \\
      --out preview.mp4
  # straight from a recording (runs the converter's detection and IK, writes no dataset)
  python -m lerobot_handshadow.preview --bag rec.bag --out preview.mp4
  # with the official meshes, and a rerun file (preview.rrd) for 3-D inspection: rerun preview.rrd
  python -m lerobot_handshadow.preview --bag rec.bag --out preview.mp4 \\
      --urdf SO-ARM100/Simulation/SO101/so101_new_calib.urdf --rerun
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.preview", description=__doc__.split(": ", 1)[1],
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--bag", type=Path, help="RealSense .bag recording")
    source.add_argument("--repo-id", help="converted LeRobotDataset, e.g. user/pick_cube")
    parser.add_argument("--root", type=Path, default=None, help="dataset folder (default: LeRobot's cache)")
    parser.add_argument("--episode", type=int, default=0, help="episode index of --repo-id (default 0)")
    parser.add_argument("--config", type=Path, default=None, help="converter YAML for --bag")
    parser.add_argument("--out", type=Path, required=True, help="output MP4")
    parser.add_argument("--urdf", type=Path, default=None,
                        help="SO-101 URDF with meshes (e.g. so101_new_calib.urdf); default: built-in model")
    parser.add_argument("--rerun", action="store_true", help="also write <out>.rrd for the rerun viewer")
    parser.add_argument("--still", type=Path, default=None, help="also write the middle frame as this PNG")
    parser.add_argument("--height", type=int, default=360, help="panel height in pixels (default 360)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    from lerobot_handshadow.preview.panels import PanelConfig
    from lerobot_handshadow.preview.render import PreviewConfig, render_preview
    from lerobot_handshadow.preview.sources import BagSource, DatasetSource

    urdf = str(args.urdf) if args.urdf else None
    config = PreviewConfig(urdf_path=urdf, panels=PanelConfig(height_px=args.height))
    rerun_path = args.out.with_suffix(".rrd") if args.rerun else None
    progress = not args.no_progress
    try:
        if args.bag is not None:
            source = BagSource(args.bag, args.config, progress=progress)
        else:
            source = DatasetSource(args.repo_id, args.root, args.episode)
        report = render_preview(source, args.out, config, rerun_path, args.still, progress=progress)
    except KeyboardInterrupt:
        logger.error("interrupted")
        return 130
    except (OSError, ValueError, RuntimeError) as err:
        logger.error("%s", err)
        return 1
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
