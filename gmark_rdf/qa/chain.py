"""The graph of thoughts of V2V-GoT-QA: which node's answer is the context of which, and how a
question's context is written from its parents' answers (official temp-QA rule).

    PARENTS[node]                                  the nodes whose answers form node's context
    chain_context(node, question, parent_texts, plan_text=...) -> question with its context

NQ2→3, {1,3}→4, 4→5, 4→6, {5,6}→7, 7→8, 8→9; NQ1 and NQ2 have no context.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from gmark_rdf.qa import text as T

PARENTS: Mapping[int, tuple[int, ...]] = {
    1: (),
    2: (),
    3: (2,),
    4: (1, 3),
    5: (4,),
    6: (4,),
    7: (5, 6),
    8: (7,),
    9: (8,),
}


def chain_context(
    node: int, question: str, parent_texts: Sequence[str], *, plan_text: str = ""
) -> str:
    """``question`` with its context rebuilt from ``parent_texts`` (``Context: <phrase>`` then
    every parent text followed by one space). NQ6's phrase (the other CAV's location and plan) is
    kept from the question's own context; NQ8's names the asker's plan ``plan_text`` (TE6)."""
    if node in (1, 2):
        return question
    body = question.split(T.CONTEXT_MARKER, 1)[0]
    if node == 6:
        old = question.split(T.CONTEXT_MARKER, 1)[1] if T.CONTEXT_MARKER in question else ""
        phrase = old.split("Notable object context: ", 1)[0] + "Notable object context: "
    elif node == 9:
        parts = "".join(
            (T.CONTEXT_PHRASE_NQ9 if "speed" in t else "") + t + " " for t in parent_texts
        )
        return body + T.CONTEXT_MARKER + parts
    elif node == 8:
        phrase = T.CONTEXT_PHRASE_NQ8.format(te6=plan_text)
    else:
        phrase = {
            3: T.CONTEXT_PHRASE_NQ3,
            4: T.CONTEXT_PHRASE_NQ4,
            5: T.CONTEXT_PHRASE_NQ5,
            7: T.CONTEXT_PHRASE_NQ7,
        }[node]
    return body + T.CONTEXT_MARKER + phrase + "".join(t + " " for t in parent_texts)
