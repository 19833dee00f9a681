"""Cooperative traffic simulator and detection model calibrated to V2V4Real (issue 3).

Stages (pure functions, seeded): ``world.simulate_scene`` (traffic truth) ->
``kit.build_frame_record`` (ray-cast visibility, kit format) -> ``to_scene.frame_to_scene``
(detection profile -> scene JSON). ``stats.compute_kit_stats`` compares kits with the real GT.
"""

from gmark_rdf.sim.synth import synth_scene

__all__ = ["synth_scene"]
