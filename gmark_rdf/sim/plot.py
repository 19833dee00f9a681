"""Bird's-eye PNG of one kit frame: boxes coloured by which CAV sees them, CAVs marked."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from gmark_rdf.sim.geometry import box_corners

COLOURS = {
    "both": (46, 160, 67),
    "only ego": (31, 119, 180),
    "only partner": (255, 127, 14),
    "none": (150, 150, 150),
    "CAV": (214, 39, 40),
}


def _category(oid: int, ego: set[int], partners: set[int]) -> str:
    e, p = oid in ego, oid in partners
    return "both" if e and p else "only ego" if e else "only partner" if p else "none"


def render_frame_png(
    record: dict[str, Any], out: Path, *, half_extent_m: float = 105.0, px_per_m: float = 4.0
) -> Path:
    """Draw ``record`` (a kit frame) from above: x forward = up, y right = right."""
    size = int(2 * half_extent_m * px_per_m)
    legend_h = 22
    img = Image.new("RGB", (size, size + legend_h), (255, 255, 255))
    draw = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        return (size / 2 + y * px_per_m, size / 2 - x * px_per_m)

    for r in range(20, int(half_extent_m) + 1, 20):  # range rings around the ego
        c = px(0, 0)
        draw.ellipse(
            [c[0] - r * px_per_m, c[1] - r * px_per_m, c[0] + r * px_per_m, c[1] + r * px_per_m],
            outline=(225, 225, 225),
        )
    vis = record.get("visible_to", {})
    ego = set(vis.get("ego", []))
    partners: set[int] = set()
    for key, ids in vis.items():
        if key != "ego":
            partners |= set(ids)
    cav_ids = set((record.get("cav_object_ids") or {}).values())
    for o in record["objects"]:
        box = np.array([[o["x"], o["y"], o["z"], o["l"], o["w"], o["h"], o["yaw_rad"]]])
        poly = [px(x, y) for x, y in box_corners(box)[0]]
        cat = _category(o["id"], ego, partners)
        draw.polygon(
            poly,
            fill=COLOURS[cat],
            outline=COLOURS["CAV"] if o["id"] in cav_ids else (40, 40, 40),
            width=3 if o["id"] in cav_ids else 1,
        )
    cavs = [(0.0, 0.0, 0.0, "ego")]
    if record.get("cav1_in_ego"):
        c = record["cav1_in_ego"]
        cavs.append((c["x"], c["y"], c["yaw_rad"], "cav1"))
    for x, y, yaw, name in cavs:
        tip = px(x + 3.5 * np.cos(yaw), y + 3.5 * np.sin(yaw))
        base = px(x, y)
        draw.line([base, tip], fill=COLOURS["CAV"], width=3)
        draw.ellipse(
            [base[0] - 5, base[1] - 5, base[0] + 5, base[1] + 5], outline=COLOURS["CAV"], width=2
        )
        draw.text((base[0] + 7, base[1] - 7), name, fill=COLOURS["CAV"])
    x0 = 6
    for name, colour in COLOURS.items():
        draw.rectangle([x0, size + 5, x0 + 12, size + 17], fill=colour)
        draw.text((x0 + 16, size + 5), name, fill=(0, 0, 0))
        x0 += 16 + 8 * len(name) + 14
    draw.text(
        (6, 6), f"{record.get('scene_name', '')} frame {record.get('frame', '')}", fill=(0, 0, 0)
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out, format="PNG", optimize=True)
    return out
