from PIL import Image

from gmark_rdf.sim.plot import COLOURS, render_frame_png


def test_plot_colours_boxes_by_visibility(tmp_path, small_scene_records):
    rec = small_scene_records[0]
    out = render_frame_png(rec, tmp_path / "f.png")
    img = Image.open(out).convert("RGB")
    assert img.size[0] == 840
    colours = {c for _, c in img.getcolors(maxcolors=1 << 20)}
    assert COLOURS["CAV"] in colours
    vis = rec["visible_to"]
    both = set(vis["ego"]) & set(vis["cav1"])
    if both:
        assert COLOURS["both"] in colours
