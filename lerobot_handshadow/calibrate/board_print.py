"""The marker board's page as a true-scale PNG (DPI in its metadata) or PDF (page size = paper size)."""

from __future__ import annotations

from pathlib import Path

from PIL import Image

from lerobot_handshadow.convert.camera_pose.marker import MarkerConfig, board_page


def write_board(
    path: Path, config: MarkerConfig, dpi: float = 300.0, pdf: bool = False
) -> tuple[Path, float]:
    """Write the page to ``path`` (``.png``; with ``pdf`` also ``path`` with suffix ``.pdf``) and
    return the PDF's or PNG's path and the exact resolution (dots per inch) used."""
    page, exact_dpi = board_page(config, dpi)
    image = Image.fromarray(page, mode="L")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    description = (
        f"ChArUco {config.squares_x}x{config.squares_y} {config.dictionary}, "
        f"square {config.square_m * 1e3:.2f} mm, marker {config.marker_m * 1e3:.2f} mm, {exact_dpi:.3f} dpi; "
        "print at 100 % (actual size)"
    )
    if pdf:
        target = path.with_suffix(".pdf")
        image.save(target, "PDF", resolution=exact_dpi, title=description)
        return target, exact_dpi
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    info.add_text("Description", description)
    image.save(path, "PNG", dpi=(exact_dpi, exact_dpi), pnginfo=info)
    return path, exact_dpi
