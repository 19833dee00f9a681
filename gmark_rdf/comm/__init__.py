"""V2X evidence messages: what one connected vehicle transmits per frame, on the wire.

One message per CAV and frame holds exactly what the scene contract (SCENE_FORMAT.md) holds
per agent — identity, pose, message time, velocity, sensor range, planned trajectory, and its
local observations before association (class, position, box size, yaw, confidence, velocity,
track id, flags). The ASN.1 module ``gmark-v2x.asn`` (beside this file) is shaped after the
ETSI CPM (TS 103 324) and SAE J3224 SDSM and encoded as unaligned PER with ``asn1tools``;
``codec`` encodes and decodes one message, ``envelope`` maps a set of messages (one per CAV of
each frame, and which station is the ego) to and from a scene JSON, ``rdf`` renders a message
as its local evidence graph.

Quantisation (the step of each field, and why). Answers are rounded to 0.1 m and the scene
JSON our kits produce is already on a millimetre grid (``perception.detection.to_observations``
rounds to 3 decimals), so steps are chosen to (a) stay at least 100x below the answers' step,
(b) carry the kits' values *exactly*, so the round trip leaves every answer as it was (tested
on the bench by ``gmark bench comm``), (c) cost bits only where they buy that.

=================  ===========  ==================  ============================================
field              step         range               why
=================  ===========  ==================  ============================================
pose x, y          1 mm         ±8,388 m            the kits' grid; a pose error moves every
                                                    object the KG places through it
pose, object yaw   0.0001 rad   ±3.2 rad (wrapped)  the kits' 0.001 rad exactly; 0.0001 rad
                                                    moves a bus corner 0.6 mm
object offset      1 mm         ±4,194 m            offsets from the sender's pose (CPM: 1 cm);
                                                    1 mm keeps the kits' values exact, and a
                                                    10 m distance test or a 0.1 m rounding never
                                                    flips on a quantisation error
object z           1 mm         ±32.7 m             exact on the kits' grid
box size l, w, h   1 mm         0 … 65.5 m          exact; occlusion sweeps use the corners
velocity vx, vy    1 mm/s       ±131 m/s            3 s predictions: 3 mm at most
confidence         0.0001       0 … 1               thresholds (≥ 0.3) and noisy-or; the kits'
                                                    0.001 exactly
message time       1 ms         0 … 2^42 ms         as the CPM's TimestampIts; latency
                                                    compensation moves by v·age: < 1 cm
sensor range       1 cm         0.01 … 10,000 m     visibility is decided at metre scale
plan time step     1 ms         1 ms … 65.5 s       the plan's waypoints are at 0.5 s
plan waypoints     1 mm         ±4,194 m            as object offsets (the heads' Q8/Q9 input)
=================  ===========  ==================  ============================================

Object ids ``<agent>/<n>`` travel as the CPM's ``objectId`` n, track ids ``<agent>-t<n>`` as a
number, the project's flags as enumerated values; any other id, track id or flag travels as
text, so every scene round-trips. Values outside a field's range are refused at encoding with
the field named, never clamped.

Simplifications, stated: positions are in one metric frame the senders share (the receiver's
scene frame), where a deployment would send WGS84 and a local tangent plane; a message carries
no confidence intervals of its own (the CPM's per-field confidences), as the scene contract has
none; one message carries at most 4,095 objects (no CPM-style segmentation).
"""
