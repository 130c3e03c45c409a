"""``python -m lerobot_handshadow.calibrate``: print the marker board, or calibrate a still camera.

    python -m lerobot_handshadow.calibrate board --out board.png [--pdf] [--dpi 300] [--config convert.yaml]
    python -m lerobot_handshadow.calibrate --bag rec.bag --out my_camera.yaml [--config convert.yaml]

The board's settings (``camera.marker``: squares, sizes, dictionary, where it lies) come from the
converter's ``--config`` file, so printing, calibrating and converting agree.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from lerobot_handshadow.calibrate.board_print import write_board
from lerobot_handshadow.calibrate.static import calibrate_recording, write_camera_yaml
from lerobot_handshadow.convert.camera_pose.track import MarkerNotFoundError
from lerobot_handshadow.convert.config import load_config


def _board_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.calibrate board",
        description="Write the marker board page at true scale (print it at 100 %, no fit-to-page).",
    )
    parser.add_argument("--out", type=Path, required=True, help="output .png (with --pdf: .pdf beside it)")
    parser.add_argument("--pdf", action="store_true", help="write a PDF whose page is the paper size")
    parser.add_argument("--dpi", type=float, default=300.0)
    parser.add_argument("--config", type=Path, default=None, help="converter config (its camera.marker)")
    args = parser.parse_args(argv)
    marker = load_config(args.config).camera.marker
    path, dpi = write_board(args.out, marker, args.dpi, args.pdf)
    print(
        f"{path}: {marker.squares_x}x{marker.squares_y} squares of {marker.square_m * 1e3:g} mm, markers "
        f"{marker.marker_m * 1e3:g} mm, {marker.dictionary}, at {dpi:.2f} dpi. Print at 100 % and check that "
        "the 100 mm bar measures 100 mm (else set camera.marker.square_m to the measured square side)."
    )
    return 0


def _calibrate_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.calibrate",
        description="Estimate a still camera's pose from a recording of the marker board and write the "
        "camera YAML the converter reads (camera: {preset: FILE}). "
        "Subcommand 'board' prints the board.",
    )
    parser.add_argument("--bag", type=Path, required=True, help="a RealSense .bag that shows the board")
    parser.add_argument("--out", type=Path, required=True, help="camera YAML to write")
    parser.add_argument("--config", type=Path, default=None, help="converter config (its camera.marker)")
    parser.add_argument("--fps", type=float, default=None, help="frames per second to read (default: all)")
    args = parser.parse_args(argv)
    marker = load_config(args.config).camera.marker
    try:
        mean, frames, total = calibrate_recording(args.bag, marker, args.fps)
    except MarkerNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    write_camera_yaml(args.out, mean, args.bag, frames, total)
    t = mean.T_base_cam.t_m
    print(
        f"{args.out}: camera at ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m in the base frame from "
        f"{int(mean.inliers.sum())} of {frames} frames with the board ({total} in the recording); "
        f"spread {mean.spread_mm:.2f} mm, {mean.spread_deg:.3f} deg RMS "
        f"(max {mean.max_mm:.2f} mm, {mean.max_deg:.3f} deg)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    if argv[:1] == ["board"]:
        return _board_main(argv[1:])
    return _calibrate_main(argv)


if __name__ == "__main__":
    sys.exit(main())
