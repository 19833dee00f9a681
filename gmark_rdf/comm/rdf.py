"""One message as RDF: its local evidence graph, in the ontology's terms for CAVs and
detections, written by the scene materializer (``rdf.materialize.local_evidence_text``).

The graph is named after the message (``…/scene/v2x/<station id>/<message time ms>``); the
sender is a ``gmark:PartnerVehicle`` unless ``role="ego"`` (the receiver's own message), its
detections are ``gmark:Detection`` entities attributed to it, positions in the shared frame.
Nothing is associated: a message is evidence before fusion.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from gmark_rdf.comm.codec import decode_message, message_to_agent
from gmark_rdf.rdf.materialize import SceneText


def message_graph_id(station_id: int, time_ms: int) -> str:
    return f"v2x/{station_id}/{time_ms}"


def message_text(data: bytes, role: Literal["ego", "partner"] = "partner",
                 where: str = "") -> SceneText:
    """The message's local evidence graph (refusals as :func:`~gmark_rdf.comm.codec.
    decode_message`)."""
    from gmark_rdf.kg.evidence import build_local_evidence
    from gmark_rdf.rdf.materialize import local_evidence_text
    from gmark_rdf.scene import parse_scene

    content = decode_message(data, where)
    agent = message_to_agent(content, "ego")  # the parser wants an ego: the sender, alone
    t_ms = content["management"]["referenceTime"]
    scene = parse_scene({"version": 1, "scene_id": message_graph_id(
        content["header"]["stationId"], t_ms), "timestamp_s": agent["timestamp_s"],
        "coordinates": "ego", "agents": [agent]})
    if role != "ego":
        sender = dataclasses.replace(scene.agents[0], role=role)
        scene = dataclasses.replace(scene, current=dataclasses.replace(
            scene.current, agents=(sender,)))
    return local_evidence_text(build_local_evidence(scene))
