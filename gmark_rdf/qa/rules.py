"""Generation rule sets: ``official`` reproduces every quirk of the released generator,
``corrected`` fixes them. The differences are listed in ``gmark_rdf/bench/RULES.md``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True, kw_only=True)
class Rules:
    """Switches of the V2V-GoT-QA generator (BENCHMARK.md §4). ``True`` = official behaviour."""

    name: str
    asker_exclusion_quirk: bool
    behind_along_ego_x: bool
    nq2_viewpoint_is_cav1: bool
    wrap_case_without_rotation: bool
    view_angle_not_normalized: bool
    nq7_context_without_substitution: bool


OFFICIAL = Rules(
    name="official",
    asker_exclusion_quirk=True,
    behind_along_ego_x=True,
    nq2_viewpoint_is_cav1=True,
    wrap_case_without_rotation=True,
    view_angle_not_normalized=True,
    nq7_context_without_substitution=True,
)
CORRECTED = Rules(
    name="corrected",
    asker_exclusion_quirk=False,
    behind_along_ego_x=False,
    nq2_viewpoint_is_cav1=False,
    wrap_case_without_rotation=False,
    view_angle_not_normalized=False,
    nq7_context_without_substitution=False,
)
RULE_SETS: dict[str, Rules] = {"official": OFFICIAL, "corrected": CORRECTED}


def get_rules(name: str | Rules) -> Rules:
    if isinstance(name, Rules):
        return name
    try:
        return RULE_SETS[name]
    except KeyError:
        raise ValueError(f"rules must be one of {sorted(RULE_SETS)}, got {name!r}") from None
