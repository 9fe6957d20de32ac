"""``make_cube_sheet``: a printable sheet of the marker cube (PNG and PDF at true scale) and its
geometry (``cube.yaml``).

The sheet is an A4 page with the cube's net: the top face in the middle, the four side faces
around it (each marker's top towards the top face, so that, folded, every marker sits as the
geometry in ``cube.yaml`` says) and the bottom face (for the handle) below. Each face is labelled
with its id in small grey type at its outer edge; a 50 mm scale bar checks the print scale (print
at 100 %, "actual size"). Cut the net out and fold it round a cube of ``cube_size`` or cut the
squares and glue them onto a 3D-printed cube. An optional second page holds a large marker to lay
on the table for ``calibrate_camera_extrinsics``.

Usage: ``rosrun teleimpedance make_cube_sheet -o cube_sheet`` (writes cube_sheet.png,
cube_sheet.pdf and, with ``--yaml``, a cube.yaml), or ``python -m teleimpedance.tracking.sheet``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from teleimpedance.tracking.cube import CubeError, CubeModel, build_cube, write_cube_yaml

A4_MM = (210.0, 297.0)
MM_PER_INCH = 25.4

# Net layout: (column, row) of each face in a 3 x 4 grid and the rotation that turns its upright
# marker image so that its top points at the top face. Ids in the order +x, +y, -x, -y, top.
_NET = (
    ((1, 0), cv2.ROTATE_180),
    ((0, 1), cv2.ROTATE_90_CLOCKWISE),
    ((1, 2), None),
    ((2, 1), cv2.ROTATE_90_COUNTERCLOCKWISE),
    ((1, 1), None),
)
_BOTTOM = (1, 3)

log = logging.getLogger("make_cube_sheet")


def _px(mm: float, dpi: int) -> int:
    return int(round(mm * dpi / MM_PER_INCH))


def _label(img: np.ndarray, text: str, org: tuple[int, int], height_px: int, grey: int) -> None:
    scale = cv2.getFontScaleFromHeight(cv2.FONT_HERSHEY_SIMPLEX, height_px, 1)
    thick = max(1, height_px // 10)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, grey, thick, cv2.LINE_AA)


def face_image(cube: CubeModel, marker_id: int, dpi: int) -> np.ndarray:
    """One face at true scale: white square of cube_size with the marker centred."""
    face_px = _px(cube.cube_size * 1e3, dpi)
    marker_px = _px(cube.marker_length * 1e3, dpi)
    img = np.full((face_px, face_px), 255, np.uint8)
    off = (face_px - marker_px) // 2
    img[off : off + marker_px, off : off + marker_px] = cv2.aruco.generateImageMarker(
        cube.aruco_dictionary(), marker_id, marker_px, None, 1
    )
    return img


def cube_sheet(cube: CubeModel, dpi: int = 300) -> np.ndarray:
    """The A4 page with the cube's net, as a grey image at ``dpi``.

    Raises:
        CubeError: the cube does not have 5 faces, or its net does not fit on A4.
    """
    if len(cube.faces) != len(_NET):
        raise CubeError(f"the sheet is for a cube with {len(_NET)} marker faces")
    size_mm = cube.cube_size * 1e3
    if 3 * size_mm > A4_MM[0] - 10 or 4 * size_mm > A4_MM[1] - 40:
        raise CubeError(f"a {size_mm:.0f} mm cube's net does not fit on A4")
    page = np.full((_px(A4_MM[1], dpi), _px(A4_MM[0], dpi)), 255, np.uint8)
    x0_mm = (A4_MM[0] - 3 * size_mm) / 2.0
    y0_mm = 18.0
    face_px = _px(size_mm, dpi)
    label_px = max(6, _px(2.0, dpi))

    def origin(col: int, row: int) -> tuple[int, int]:
        return _px(x0_mm + col * size_mm, dpi), _px(y0_mm + row * size_mm, dpi)

    for face, ((col, row), rot) in zip(cube.faces, _NET, strict=True):
        tile = face_image(cube, face.marker_id, dpi)
        # Label at the face's bottom edge (in the upright face), rotated with the face.
        _label(
            tile, f"id {face.marker_id}", (label_px // 2, face_px - label_px // 2), label_px, 150
        )
        if rot is not None:
            tile = cv2.rotate(tile, rot)
        x, y = origin(col, row)
        page[y : y + face_px, x : x + face_px] = tile[: page.shape[0] - y, : page.shape[1] - x]
    # Bottom face: the handle's place.
    x, y = origin(*_BOTTOM)
    c = (x + face_px // 2, y + face_px // 2)
    cv2.circle(page, c, face_px // 6, 160, max(1, _px(0.3, dpi)), cv2.LINE_AA)
    _label(page, "handle", (c[0] - face_px // 5, c[1] + face_px // 3), label_px, 150)
    # Fold lines (thin grey) around every square of the net.
    for (col, row), _ in (*_NET, (_BOTTOM, None)):
        x, y = origin(col, row)
        cv2.rectangle(page, (x, y), (x + face_px - 1, y + face_px - 1), 170, 1)
    # Title, scale bar.
    _label(
        page,
        f"ArUco cube: {cube.dictionary}, markers {cube.marker_length * 1e3:.1f} mm, "
        f"cube {size_mm:.1f} mm. Print at 100 % (actual size).",
        (_px(10, dpi), _px(10, dpi)),
        _px(3.0, dpi),
        0,
    )
    bar_y = _px(A4_MM[1] - 14, dpi)
    bar_x = _px(10, dpi)
    cv2.rectangle(page, (bar_x, bar_y), (bar_x + _px(50, dpi), bar_y + _px(2, dpi)), 0, -1)
    for k in range(6):
        xk = bar_x + _px(10 * k, dpi)
        cv2.line(
            page, (xk, bar_y - _px(2, dpi)), (xk, bar_y + _px(2, dpi)), 0, max(1, _px(0.3, dpi))
        )
    _label(page, "50 mm", (bar_x + _px(53, dpi), bar_y + _px(2, dpi)), _px(3.0, dpi), 0)
    return page


def table_marker_page(dictionary: str, marker_id: int, length: float, dpi: int = 300) -> np.ndarray:
    """An A4 page with one marker of side ``length`` [m] for the extrinsic calibration."""
    page = np.full((_px(A4_MM[1], dpi), _px(A4_MM[0], dpi)), 255, np.uint8)
    side = _px(length * 1e3, dpi)
    if side > page.shape[1] - _px(30, dpi):
        raise CubeError(f"a {length * 1e3:.0f} mm table marker does not fit on A4")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    x = (page.shape[1] - side) // 2
    y = _px(40, dpi)
    page[y : y + side, x : x + side] = cv2.aruco.generateImageMarker(d, marker_id, side, None, 1)
    _label(
        page,
        f"table marker {dictionary} id {marker_id}, {length * 1e3:.1f} mm: defines human_world "
        "(x right, y up on this page, z out of the table)",
        (_px(10, dpi), _px(15, dpi)),
        _px(3.0, dpi),
        0,
    )
    bar_y = y + side + _px(15, dpi)
    bar_x = _px(10, dpi)
    cv2.rectangle(page, (bar_x, bar_y), (bar_x + _px(50, dpi), bar_y + _px(2, dpi)), 0, -1)
    _label(page, "50 mm", (bar_x + _px(53, dpi), bar_y + _px(2, dpi)), _px(3.0, dpi), 0)
    return page


def write_pdf(pages: Sequence[np.ndarray], path: Path, dpi: int) -> None:
    """Write grey page images as an A4 PDF at true scale (matplotlib, one figure per page)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    with PdfPages(path) as pdf:
        for page in pages:
            fig = plt.figure(figsize=(A4_MM[0] / MM_PER_INCH, A4_MM[1] / MM_PER_INCH))
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.imshow(page, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_axis_off()
            pdf.savefig(fig, dpi=dpi)
            plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Printable ArUco cube sheet (PNG + PDF) and cube.yaml"
    )
    parser.add_argument("-o", "--output", default="cube_sheet", help="output path without suffix")
    parser.add_argument("--marker-length", type=float, default=0.045, help="marker side [m]")
    parser.add_argument("--cube-size", type=float, default=0.06, help="cube side [m]")
    parser.add_argument(
        "--interface-offset", type=float, default=0.09, help="cube centre above the grasp point [m]"
    )
    parser.add_argument(
        "--ids", type=int, nargs=5, default=[0, 1, 2, 3, 4], help="ids +x +y -x -y top"
    )
    parser.add_argument("--dictionary", default="DICT_4X4_50")
    parser.add_argument("--dpi", type=int, default=300)
    parser.add_argument("--yaml", help="also write the cube geometry to this cube.yaml")
    parser.add_argument(
        "--table-marker-id", type=int, help="add a page with a table marker of this id"
    )
    parser.add_argument("--table-marker-length", type=float, default=0.15, help="its side [m]")
    parser.add_argument("-q", "--quiet", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    try:
        cube = build_cube(
            args.marker_length, args.cube_size, args.interface_offset, args.ids, args.dictionary
        )
        pages = [cube_sheet(cube, args.dpi)]
        if args.table_marker_id is not None:
            if args.table_marker_id in args.ids:
                raise CubeError("the table marker id must differ from the cube's ids")
            pages.append(
                table_marker_page(
                    args.dictionary, args.table_marker_id, args.table_marker_length, args.dpi
                )
            )
        out = Path(args.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out.with_suffix(".png")), pages[0], [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if len(pages) > 1:
            cv2.imwrite(str(out.with_name(out.name + "_table.png")), pages[1])
        write_pdf(pages, out.with_suffix(".pdf"), args.dpi)
        log.info("wrote %s and %s", out.with_suffix(".png"), out.with_suffix(".pdf"))
        if args.yaml:
            write_cube_yaml(
                cube,
                args.yaml,
                "# Cube geometry written by make_cube_sheet (see config/cube.yaml for the keys).\n",
            )
            log.info("wrote %s", args.yaml)
    except (CubeError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
