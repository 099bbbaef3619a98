"""A method's setting (epsilon, alpha, gamma and where it came from) and its one text form.

It sits in the lowest layer so that every reader of a setting, the figures included, prints it
the same way (docs/design.md §1.3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

#: The parameters of a setting, in the order they are printed, with their thesis symbols.
SYMBOLS = {"epsilon": "ε", "alpha": "α", "gamma": "γ"}


def setting_text(values: Mapping, *, names: bool = False, sep: str = ", ") -> str:
    """``ε=0.01, α=0.5, γ=1`` of any parameters in ``values`` (a subset is fine; others, such
    as ``c``, follow under their own names); ``names=True`` spells them out
    (``epsilon=0.01``), as a CSV cell does. The only formatter of a setting."""
    keys = [k for k in SYMBOLS if k in values] + [k for k in values
                                                  if k not in SYMBOLS and k != "source"]
    return sep.join(f"{k if names else SYMBOLS.get(k, k)}={float(values[k]):g}" for k in keys)


@dataclass(frozen=True)
class Setting:
    """One method's parameters and ``source``: where they come from (``"parameter study"``,
    the thesis's note on a published value, ...)."""

    epsilon: float
    alpha: float
    gamma: float
    source: str = ""

    @classmethod
    def of(cls, value, source: str | None = None) -> "Setting":
        """A :class:`Setting` from a Setting, a mapping with ``epsilon``, ``alpha``, ``gamma``
        (and ``source``), or a tuple ``(epsilon, alpha, gamma[, source])``."""
        if isinstance(value, Setting):
            s = value
        elif isinstance(value, Mapping):
            missing = [k for k in SYMBOLS if k not in value]
            if missing:
                raise ValueError(f"a setting needs epsilon, alpha and gamma; {dict(value)!r} "
                                 f"lacks {', '.join(missing)}")
            s = cls(*(float(value[k]) for k in SYMBOLS), str(value.get("source", "")))
        elif isinstance(value, (tuple, list)) and len(value) in (3, 4):
            s = cls(*(float(v) for v in value[:3]), str(value[3]) if len(value) == 4 else "")
        else:
            raise TypeError(f"a setting is a Setting, a dict with epsilon, alpha, gamma or a "
                            f"tuple (epsilon, alpha, gamma[, source]); got {value!r}")
        return s if source is None else cls(s.epsilon, s.alpha, s.gamma, source)

    def values(self) -> dict:
        """``{"epsilon", "alpha", "gamma"}``: the numbers only."""
        return {"epsilon": self.epsilon, "alpha": self.alpha, "gamma": self.gamma}

    def as_dict(self) -> dict:
        """The numbers and ``source``, as ``summary.json`` records a chosen setting."""
        return {**self.values(), "source": self.source}

    def text(self, **kw) -> str:
        """:func:`setting_text` of the numbers."""
        return setting_text(self.values(), **kw)
