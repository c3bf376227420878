"""The live heads' levels of detail: what a 64 x 64 frame can show, chosen by its pixel error (docs/benchmarks.md).
Apart from :mod:`.heads` so that the procedural heads and the HeadModel protocol both import it without a
circle."""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Detail:
    """A level of detail of the live heads: the skull's sphere (None: the icosphere of
    ``synthetic.shape.SUBDIVISIONS``, else a
    geodesic sphere of this many divisions per icosahedron edge, 20 n^2 faces) and the slices and stacks of
    MuJoCo's primitives (eyeballs, irises, pupils, ears, lenses; None: MuJoCo's default tessellation)."""

    frequency: int | None
    primitives: tuple[int, int] | None


# Chosen by the rule in docs/benchmarks.md (the pixel error of the 64 x 64 observation against "full").
HEAD_DETAILS = {"full": Detail(None, None), "high": Detail(28, (12, 6)), "medium": Detail(24, (12, 6)),
                "low": Detail(20, (12, 6)), "lowest": Detail(16, (12, 6))}
HEAD_DETAIL = "medium"  # the envs' default (their v1 ids); v0 draws "full"


def check_head_detail(detail) -> Detail:
    """The Detail named ``detail`` (a key of HEAD_DETAILS), else a ValueError naming the choices."""
    if not isinstance(detail, str) or detail not in HEAD_DETAILS:
        raise ValueError(f"head_detail must be one of {tuple(HEAD_DETAILS)}, got {detail!r}")
    return HEAD_DETAILS[detail]
