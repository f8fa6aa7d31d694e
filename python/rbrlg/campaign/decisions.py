"""Conformity decisions (docs/theory.md, "Test campaigns"): a measured quantity against its
specification limit, by the rule the campaign names."""

from __future__ import annotations

from typing import Any

from .manifest import Limit

__all__ = ["RULES", "decide"]

#: What each rule decides, and the risk it implies (the report prints it).
RULES = {
    "guard_band": ("guard-banded acceptance (JCGM 106:2012, ISO 14253-1): pass when the whole {coverage:.0%} "
                   "interval is within the limit, fail when it is wholly outside, indeterminate otherwise; "
                   "the risk of passing a non-conforming unit (specific consumer's risk) is then at most "
                   "{risk:.1%}, and so is that of failing a conforming one"),
    "simple": ("simple acceptance (JCGM 106:2012, 8.2): the measured value against the limit, its "
               "uncertainty not considered; at a value near the limit either risk approaches 50 %"),
}


def decide(quantity: dict[str, Any], limit: Limit, rule: str) -> str:
    """``"pass"``, ``"fail"`` or ``"indeterminate"`` for a quantity (``value`` and its
    ``interval`` at the campaign's coverage) against ``limit`` by ``rule``. A quantity that
    was not measured, or whose interval is unknown, is indeterminate."""
    value, interval = quantity.get("value"), quantity.get("interval")
    upper = limit.side == "max"
    if rule == "simple":
        if value is None:
            if interval is not None and upper and interval[1] <= limit.value:
                return "pass"  # an unresolved term below its upper limit
            return "indeterminate"
        return "pass" if (value <= limit.value if upper else value >= limit.value) else "fail"
    if interval is None:
        return "indeterminate"
    lo, hi = interval
    if upper:
        return "pass" if hi <= limit.value else "fail" if lo > limit.value else "indeterminate"
    return "pass" if lo >= limit.value else "fail" if hi < limit.value else "indeterminate"
