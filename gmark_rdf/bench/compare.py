"""Generated questions vs released V2V-GoT-QA records: how many texts agree, and how closely.

    compare_records(generated, reference) -> Comparison
    classify_text(reference, generated) -> EXACT | WITHIN_STEP | OTHER (+ sign-of-zero flag)
    format_comparison(comparison) -> str (one line per node and a total)

Records are matched by (node, scenario_index, local_timestamp_index, asker_cav_id). For every
reference record two texts are classed: the answer, and the question up to its first ``?`` (after
it the released files carry the context the evaluated model predicted, not the generator's).

* ``exact``: the same string;
* ``within_step``: the same text once every number is set aside, and every pair of numbers
  differs by at most one step of its last printed decimal (0.1 for ``8.6``); a zero of the other
  sign (``-0.0`` against ``0.0``) is within a step and also counted in ``sign_of_zero`` when it is
  the only kind of difference;
* ``other``: anything else (other words, another number of numbers, a larger difference).

Reference records without a generated counterpart are ``missing`` (for example a frame whose
3 s future has no poses in the kit) and are not part of the texts' denominators.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

from gmark_rdf.bench.records import QARecord

EXACT = "exact"
WITHIN_STEP = "within_step"
OTHER = "other"
_NUMBER = re.compile(r"-?\d+(?:\.(\d+))?")
_STEP_SLACK = 1e-9  # decimal steps are not exact in binary

Key = tuple[int, int, int, str]  # node, scenario_index, local_timestamp_index, asker_cav_id


def _key(r: QARecord) -> Key:
    return (r.node, r.scenario_index, r.local_timestamp_index, r.asker_cav_id)


def question_head(question: str) -> str:
    """The question up to (without) its first ``?``: the generator's own text."""
    return question.split("?", 1)[0]


def classify_text(reference: str, generated: str) -> tuple[str, bool]:
    """(class, sign_of_zero_only) of ``generated`` against ``reference`` (module docstring)."""
    if reference == generated:
        return EXACT, False
    ref_nums, gen_nums = list(_NUMBER.finditer(reference)), list(_NUMBER.finditer(generated))
    if len(ref_nums) != len(gen_nums) or _NUMBER.sub("#", reference) != _NUMBER.sub("#", generated):
        return OTHER, False
    zero_sign_only = True
    for a, b in zip(ref_nums, gen_nums, strict=True):
        if a.group(0) == b.group(0):
            continue
        x, y = float(a.group(0)), float(b.group(0))
        decimals = max(len(a.group(1) or ""), len(b.group(1) or ""))
        if abs(x - y) > 10.0**-decimals + _STEP_SLACK:
            return OTHER, False
        zero_sign_only = zero_sign_only and x == y  # only -0.0 vs 0.0 compare equal
    return WITHIN_STEP, zero_sign_only


@dataclass(slots=True)
class Tally:
    """Counts of one text kind (answers or question heads) over a set of records."""

    exact: int = 0
    within_step: int = 0
    sign_of_zero: int = 0  # of within_step: the only differences are signs of zeros
    other: int = 0

    @property
    def total(self) -> int:
        return self.exact + self.within_step + self.other

    def add(self, kind: str, zero_sign_only: bool) -> None:
        if kind == EXACT:
            self.exact += 1
        elif kind == WITHIN_STEP:
            self.within_step += 1
            self.sign_of_zero += int(zero_sign_only)
        else:
            self.other += 1

    def exact_share(self) -> float:
        return self.exact / self.total if self.total else 1.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Difference:
    """One text that is not exact."""

    node: int
    scenario_index: int
    local_timestamp_index: int
    asker_cav_id: str
    text: str  # "answer" or "question"
    kind: str  # WITHIN_STEP or OTHER
    reference: str
    generated: str


@dataclass(slots=True)
class NodeComparison:
    reference: int = 0
    matched: int = 0
    answers: Tally = field(default_factory=Tally)
    questions: Tally = field(default_factory=Tally)


@dataclass(frozen=True, slots=True, kw_only=True)
class Comparison:
    nodes: dict[int, NodeComparison]
    missing: tuple[Key, ...]
    duplicates: int  # reference records repeating a key (the first one is compared)
    differences: tuple[Difference, ...]

    def total(self) -> NodeComparison:
        out = NodeComparison()
        for n in self.nodes.values():
            out.reference += n.reference
            out.matched += n.matched
            for mine, theirs in ((out.answers, n.answers), (out.questions, n.questions)):
                mine.exact += theirs.exact
                mine.within_step += theirs.within_step
                mine.sign_of_zero += theirs.sign_of_zero
                mine.other += theirs.other
        return out

    def to_dict(self) -> dict[str, object]:
        def node(n: NodeComparison) -> dict[str, object]:
            return {
                "reference": n.reference,
                "matched": n.matched,
                "answers": asdict(n.answers) | {"exact_share": n.answers.exact_share()},
                "questions": asdict(n.questions) | {"exact_share": n.questions.exact_share()},
            }

        return {
            "total": node(self.total()),
            "nodes": {f"nq{k}": node(v) for k, v in sorted(self.nodes.items())},
            "missing": [
                {"node": k[0], "scenario_index": k[1], "local_timestamp_index": k[2], "asker": k[3]}
                for k in self.missing
            ],
            "duplicates": self.duplicates,
            "differences": [asdict(d) for d in self.differences],
        }


def compare_records(generated: Iterable[QARecord], reference: Iterable[QARecord]) -> Comparison:
    """Class every reference record's answer and question head against the generated record of
    the same (node, scene, frame, asker)."""
    ours: dict[Key, QARecord] = {}
    for r in generated:
        ours.setdefault(_key(r), r)
    nodes: dict[int, NodeComparison] = {}
    missing: list[Key] = []
    differences: list[Difference] = []
    seen: set[Key] = set()
    duplicates = 0
    for ref in reference:
        k = _key(ref)
        if k in seen:
            duplicates += 1
            continue
        seen.add(k)
        nc = nodes.setdefault(ref.node, NodeComparison())
        nc.reference += 1
        gen = ours.get(k)
        if gen is None:
            missing.append(k)
            continue
        nc.matched += 1
        pairs = (
            ("answer", ref.answer, gen.answer, nc.answers),
            ("question", question_head(ref.question), question_head(gen.question), nc.questions),
        )
        for text, a, b, tally in pairs:
            kind, zero_only = classify_text(a, b)
            tally.add(kind, zero_only)
            if kind != EXACT:
                differences.append(
                    Difference(
                        node=k[0],
                        scenario_index=k[1],
                        local_timestamp_index=k[2],
                        asker_cav_id=k[3],
                        text=text,
                        kind=kind,
                        reference=a,
                        generated=b,
                    )
                )
    return Comparison(
        nodes=dict(sorted(nodes.items())),
        missing=tuple(missing),
        duplicates=duplicates,
        differences=tuple(differences),
    )


_COLUMNS = ("exact", "1 step", "(±0)", "other", "exact%")


def _cells(t: Tally) -> list[str]:
    return [
        str(t.exact),
        str(t.within_step),
        f"({t.sign_of_zero})",
        str(t.other),
        f"{100 * t.exact_share():.1f}%",
    ]


def format_comparison(c: Comparison, *, show: int = 10) -> str:
    """A table (per node and in all: records, matched, then answers and question heads as
    exact / within one step (of which sign of zero) / other / exact share) and the first
    ``show`` differences."""
    table = [
        ["", "", "", "answers", "", "", "", "", "questions", "", "", "", ""],
        ["node", "records", "matched", *_COLUMNS, *_COLUMNS],
    ]
    items: Sequence[tuple[str, NodeComparison]] = [
        *((f"NQ{k}", v) for k, v in c.nodes.items()),
        ("all", c.total()),
    ]
    for name, n in items:
        table.append(
            [name, str(n.reference), str(n.matched), *_cells(n.answers), *_cells(n.questions)]
        )
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    rows = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in table
    ]
    if c.missing:
        rows.append(f"{len(c.missing)} reference record(s) have no generated record (missing):")
        rows += [f"  NQ{k[0]} scene {k[1]} frame {k[2]} asker {k[3]}" for k in c.missing[:show]]
    if c.duplicates:
        rows.append(f"{c.duplicates} reference record(s) repeat a key (the first was compared)")
    for d in c.differences[:show]:
        rows.append(
            f"NQ{d.node} scene {d.scenario_index} frame {d.local_timestamp_index} asker "
            f"{d.asker_cav_id} {d.text} ({d.kind}):\n  reference: {d.reference}\n"
            f"  generated: {d.generated}"
        )
    if len(c.differences) > show:
        rows.append(f"... {len(c.differences) - show} more difference(s) (see --out)")
    return "\n".join(rows)
