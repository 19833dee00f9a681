"""The gmark vocabulary, once: an rdflib ``DefinedNamespace`` (misspelt terms raise) and the
same terms as pyoxigraph nodes for the hot path.
"""

from __future__ import annotations

from functools import cache
from typing import Final

import pyoxigraph as ox
from rdflib import URIRef
from rdflib.namespace import DefinedNamespace, Namespace

NS: Final = "https://w3id.org/gmark/ns#"
PROV_NS: Final = "http://www.w3.org/ns/prov#"
SOSA_NS: Final = "http://www.w3.org/ns/sosa/"
RDF_TYPE: Final = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type"
XSD_NS: Final = "http://www.w3.org/2001/XMLSchema#"


class GMARK(DefinedNamespace):
    """Terms of ``ontology/gmark.ttl``."""

    _NS = Namespace(NS)
    _fail = True

    # classes
    Scene: URIRef
    CAV: URIRef
    EgoVehicle: URIRef
    PartnerVehicle: URIRef
    PerceptionActivity: URIRef
    Detection: URIRef
    ObjectHypothesis: URIRef
    CandidateHypothesis: URIRef
    Association: URIRef
    AssociationPlan: URIRef
    ClassGate: URIRef
    Perspective: URIRef
    PlannedTrajectory: URIRef
    Waypoint: URIRef
    ObjectClass: URIRef
    VisibilityState: URIRef
    EvidenceStatus: URIRef
    TrackState: URIRef
    # individuals
    Car: URIRef
    Truck: URIRef
    Bus: URIRef
    Motorcycle: URIRef
    Bicycle: URIRef
    Pedestrian: URIRef
    Unknown: URIRef
    Visible: URIRef
    Occluded: URIRef
    Uncertain: URIRef
    EgoOnly: URIRef
    PartnerOnly: URIRef
    Cooperative: URIRef
    # properties
    sceneId: URIRef
    timestamp: URIRef
    coordinates: URIRef
    hasAgent: URIRef
    hasHypothesis: URIRef
    agentId: URIRef
    obsId: URIRef
    hypId: URIRef
    trackId: URIRef
    flag: URIRef
    x: URIRef
    y: URIRef
    z: URIRef
    length: URIRef
    width: URIRef
    height: URIRef
    yaw: URIRef
    vx: URIRef
    vy: URIRef
    sensorRange: URIRef
    latency: URIRef
    objectClass: URIRef
    confidence: URIRef
    uncertainty: URIRef
    disagreement: URIRef
    spread: URIRef
    classConflict: URIRef
    freeSpaceConflict: URIRef
    trust: URIRef
    conflictsWithEgoFreeSpace: URIRef
    relevance: URIRef
    supportCount: URIRef
    agentCount: URIRef
    evidenceStatus: URIRef
    provenanceAgent: URIRef
    cooperativelySupported: URIRef
    lowConflict: URIRef
    usedGate: URIRef
    gate: URIRef
    positionWeighting: URIRef
    measuredRange: URIRef
    detectorSigma: URIRef
    detectorSigmaPerMetre: URIRef
    partnerPoseSigma: URIRef
    partnerYawSigma: URIRef
    hasPerspective: URIRef
    ofHypothesis: URIRef
    forAgent: URIRef
    visibility: URIRef
    occludedBy: URIRef
    distance: URIRef
    longitudinal: URIRef
    lateral: URIRef
    pathDistance: URIRef
    pathTime: URIRef
    frontOf: URIRef
    behind: URIRef
    leftOf: URIRef
    rightOf: URIRef
    near: URIRef
    coincidesWith: URIRef
    nearTrajectory: URIRef
    pathRelevant: URIRef
    occludes: URIRef
    hasPlannedTrajectory: URIRef
    waypoint: URIRef
    index: URIRef
    timeOffset: URIRef
    timeStep: URIRef
    hasPredecessor: URIRef
    trackAge: URIRef
    heading: URIRef
    turnRate: URIRef


CLASS_TERMS: Final = {
    "car": "Car",
    "truck": "Truck",
    "bus": "Bus",
    "motorcycle": "Motorcycle",
    "bicycle": "Bicycle",
    "pedestrian": "Pedestrian",
    "unknown": "Unknown",
}
VISIBILITY_TERMS: Final = ("Visible", "Occluded", "Uncertain")  # indexed by Visibility
STATUS_TERMS: Final = ("EgoOnly", "PartnerOnly", "Cooperative")  # indexed by Status
SECTOR_TERMS: Final = ("frontOf", "behind", "leftOf", "rightOf")  # indexed by Sector


class _Ox:
    """pyoxigraph NamedNodes of the vocabulary, checked against :class:`GMARK`."""

    def __getattr__(self, name: str) -> ox.NamedNode:
        node = ox.NamedNode(str(getattr(GMARK, name)))
        setattr(self, name, node)
        return node


G: Final = _Ox()
RDF_TYPE_NODE: Final = ox.NamedNode(RDF_TYPE)


@cache
def prov(name: str) -> ox.NamedNode:
    return ox.NamedNode(PROV_NS + name)


@cache
def sosa(name: str) -> ox.NamedNode:
    return ox.NamedNode(SOSA_NS + name)
