"""The search space: the free gains of one controller, each with bounds the theory allows.

One ``[[gain]]`` table per free gain (or per pair) of a tuning spec::

    [[gain]]
    name = "k_a"          # a field of the controller's gains dataclass
    low = 0.5             # bounds, inclusive
    high = 20.0
    log = true            # sample uniformly in log (bounds > 0)
    # integer = true      # whole numbers only

    [[gain]]
    name = ["a", "b"]     # a pair sampled together: the odd integers a, b with 1 < a/b < 2 of (16)
    max = 15              # largest a and b considered

Before anything runs, every bound is checked against the controller's own validation
(``GainsType.__post_init__``, the theory's constraints: a, b odd with 1 < a/b < 2, 0 < ξ < 1,
positive gains) and against its warnings (k_c > 1 for Levant's differentiator): a bound the theory
rules out is an ``InputError``. Every constraint of the built-in controllers is an interval in one
gain (or the pair), so a box whose corners pass contains only admissible gains, and the search
never proposes gains the theory rules out.

A pair is searched as one integer ``"a/b"``: the index into the admissible pairs sorted by the
ratio a/b, so that neighbouring indices are neighbouring exponents.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from fractions import Fraction

from so3control._text import suggest
from so3control.components.controllers import controller_class
from so3control.exceptions import InputError, InputWarning
from so3control.validate import check_keys, string

GAIN_KEYS = ("name", "low", "high", "log", "integer", "max")
PAIR_GAINS = {("a", "b")}  # pairs the theory constrains together


@dataclasses.dataclass(frozen=True)
class FreeGain:
    """One free gain (``names`` of length 1) or one pair (length 2, ``pairs`` its admissible values)."""

    names: tuple[str, ...]
    low: float = math.nan
    high: float = math.nan
    log: bool = False
    integer: bool = False
    pairs: tuple[tuple[int, int], ...] = ()

    @property
    def key(self) -> str:
        """Its name in the study (``"k_a"``, ``"a/b"``)."""
        return "/".join(self.names)

    def distribution(self):
        import optuna.distributions as od

        if self.pairs:
            return od.IntDistribution(0, len(self.pairs) - 1)
        if self.integer:
            return od.IntDistribution(int(self.low), int(self.high), log=self.log)
        return od.FloatDistribution(self.low, self.high, log=self.log)

    def decode(self, value) -> dict[str, float]:
        """The gains for a value of its study parameter."""
        if self.pairs:
            a, b = self.pairs[int(value)]
            return {"a": float(a), "b": float(b)}
        return {self.names[0]: float(int(value)) if self.integer else float(value)}

    def encode(self, gains: dict):
        """Its study parameter for gains, or None when they lie outside its bounds."""
        if self.pairs:
            pair = (int(gains["a"]), int(gains["b"]))
            return self.pairs.index(pair) if pair in self.pairs else None
        v = float(gains[self.names[0]])
        if not self.low <= v <= self.high or (self.integer and not v.is_integer()):
            return None
        return int(v) if self.integer else v

    def normalized(self) -> dict:
        if self.pairs:
            return {"name": list(self.names), "max": max(max(p) for p in self.pairs)}
        return {"name": self.names[0], "low": self.low, "high": self.high, "log": self.log, "integer": self.integer}

    def describe(self) -> str:
        if self.pairs:
            return f"{self.key}: odd pairs with 1 < a/b < 2 up to {max(max(p) for p in self.pairs)} ({len(self.pairs)})"
        scale = ", log" if self.log else ""
        kind = "integer " if self.integer else ""
        return f"{self.key}: {kind}[{self.low:g}, {self.high:g}]{scale}"


@dataclasses.dataclass(frozen=True)
class Space:
    """The free gains of one controller (type, preset, fixed gains)."""

    controller_type: str
    preset: str | None
    fixed: dict
    gains: tuple[FreeGain, ...]

    def distributions(self) -> dict:
        return {g.key: g.distribution() for g in self.gains}

    def decode(self, params: dict) -> dict[str, float]:
        """The free gains' values for a study's parameters."""
        out: dict[str, float] = {}
        for g in self.gains:
            out.update(g.decode(params[g.key]))
        return out

    def start_gains(self) -> dict[str, float]:
        """Every gain of the starting point: the preset with the fixed gains."""
        cls = controller_class(self.controller_type)
        preset = self.preset or cls.DEFAULT_PRESET
        return {**cls.PRESETS[preset], **self.fixed}

    def start_params(self) -> dict | None:
        """The study parameters of the starting point, or None when it lies outside the space."""
        start = self.start_gains()
        out = {}
        for g in self.gains:
            v = g.encode(start)
            if v is None:
                return None
            out[g.key] = v
        return out

    def controller_table(self, free: dict) -> dict:
        """The ``[controller]`` table of a candidate (type, preset, every changed gain)."""
        t = {"type": self.controller_type}
        if self.preset:
            t["preset"] = self.preset
        t["gains"] = {**self.fixed, **{k: _plain_number(v) for k, v in free.items()}}
        return t

    def normalized(self) -> dict:
        return {"type": self.controller_type, "preset": self.preset, "gains": dict(self.fixed),
                "free": [g.normalized() for g in self.gains]}


def _plain_number(v: float):
    return int(v) if float(v).is_integer() and abs(v) < 2**53 else float(v)


def _odd_pairs(top: int) -> tuple[tuple[int, int], ...]:
    """Odd a, b ≤ top with 1 < a/b < 2, in lowest terms, sorted by a/b (then by size)."""
    pairs = {}
    for b in range(1, top + 1, 2):
        for a in range(b + 2, min(2 * b, top + 1), 2):
            f = Fraction(a, b)
            if f.numerator % 2 and f.denominator % 2:
                pairs.setdefault(f, (a, b))
    return tuple(pairs[f] for f in sorted(pairs))


def _number(where: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"`{where}` must be a finite number, got {v!r}")
    return float(v)


def _check_admissible(cls, preset: str, fixed: dict, where: str, values: dict, shown: dict | None = None) -> None:
    """An InputError when the controller's gains reject ``values`` (with the others at the start),
    or warn about them (the theory's soft constraints, e.g. k_c > 1, are hard for the search)."""
    gains = {**cls.PRESETS[preset], **fixed, **values}
    shown = ", ".join(f"{k} = {v:g}" for k, v in (values if shown is None else shown).items())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", InputWarning)
            cls.GainsType(**gains)
    except (InputError, InputWarning) as e:
        raise InputError(f"`{where}`: {shown} is outside what the theory allows for {cls.name!r} ({e}); "
                         "narrow the bounds") from None


def parse_space(controller: dict, raw_gains, where: str = "", max_pair: int = 199) -> Space:
    """The ``[controller]`` table (type, preset, fixed gains) and its ``[[gain]]`` list, validated."""
    if not isinstance(controller, dict):
        raise InputError(f"`{where}controller` must be a table with `type` (and `preset`, `gains`)")
    check_keys(f"{where}controller.", controller, ("type", "preset", "gains", "gain", "label", "only"))
    ctype = controller.get("type", "continuous_smc")
    cls = controller_class(ctype)
    preset = string(f"{where}controller.preset", controller.get("preset"), optional=True)
    if preset is not None and preset not in cls.PRESETS:
        raise InputError(f"`{where}controller.preset` = {preset!r} is not a preset of {cls.name!r}"
                         + suggest(preset, cls.PRESETS))
    fields = [f.name for f in dataclasses.fields(cls.GainsType)]
    fixed = controller.get("gains", {}) or {}
    check_keys(f"{where}controller.gains.", fixed, fields)
    fixed = {k: _number(f"{where}controller.gains.{k}", v) for k, v in fixed.items()}
    p = preset or cls.DEFAULT_PRESET
    if isinstance(raw_gains, dict):
        raw_gains = [raw_gains]
    if not isinstance(raw_gains, list) or not raw_gains:
        raise InputError(f"`{where}gain` must list at least one free gain ([[gain]] name = ..., low = ..., "
                         f"high = ...); gains of {cls.name!r}: {', '.join(fields)}")
    out, seen = [], set()
    for i, g in enumerate(raw_gains):
        w = f"{where}gain[{i}]"
        if not isinstance(g, dict) or "name" not in g:
            raise InputError(f"`{w}` must be a table with `name` (a gain of {cls.name!r}: {', '.join(fields)})")
        check_keys(f"{w}.", g, GAIN_KEYS)
        name = g["name"]
        names = tuple(name) if isinstance(name, list) else (name,)
        for n in names:
            if not isinstance(n, str) or n not in fields:
                raise InputError(f"`{w}.name`: {n!r} is not a gain of {cls.name!r}" + suggest(n, fields))
            if n in seen:
                raise InputError(f"`{w}.name`: gain {n!r} is free twice; give each gain once")
            if n in fixed:
                raise InputError(f"`{w}.name`: gain {n!r} is both free and fixed in `controller.gains`; drop one")
            seen.add(n)
        if len(names) == 2:
            if tuple(names) not in PAIR_GAINS:
                raise InputError(f"`{w}.name` = {list(names)} is not a pair the theory constrains together; "
                                 f"pairs: {[list(p) for p in sorted(PAIR_GAINS)]}")
            extra = set(g) - {"name", "max"}
            if extra:
                raise InputError(f"`{w}`: a pair takes only `max` (the largest a and b), not {sorted(extra)}")
            top = g.get("max", 15)
            if isinstance(top, bool) or not isinstance(top, int) or top < 5:
                raise InputError(f"`{w}.max` must be a whole number ≥ 5 (the smallest pair is a/b = 5/3), got {top!r}")
            if top > max_pair:
                raise InputError(f"`{w}.max` = {top:,} is more than `limits.max_pair` = {max_pair:,} (its pairs are "
                                 "enumerated, about max²/8 of them); give a smaller `max`, or raise `max_pair` in "
                                 "the spec's [limits] table")
            out.append(FreeGain(names, pairs=_odd_pairs(top)))
            continue
        if len(names) != 1:
            raise InputError(f"`{w}.name` must be a gain name or a pair [\"a\", \"b\"], got {name!r}")
        n = names[0]
        if n in ("a", "b"):
            raise InputError(f"`{w}.name`: {n!r} is constrained with its partner (odd, 1 < a/b < 2); "
                             "give the pair: name = [\"a\", \"b\"], max = 15")
        for req in ("low", "high"):
            if req not in g:
                raise InputError(f"`{w}` ({n}) needs `{req}`")
        lo, hi = _number(f"{w}.low", g["low"]), _number(f"{w}.high", g["high"])
        if not lo < hi:
            raise InputError(f"`{w}` ({n}): low = {lo:g} must be below high = {hi:g}; give low < high")
        log = g.get("log", False)
        integer = g.get("integer", False)
        for flag, v in (("log", log), ("integer", integer)):
            if not isinstance(v, bool):
                raise InputError(f"`{w}.{flag}` must be true or false, got {v!r}")
        if log and lo <= 0:
            raise InputError(f"`{w}` ({n}): a log scale needs low > 0, got {lo:g}")
        if integer and not (lo.is_integer() and hi.is_integer()):
            raise InputError(f"`{w}` ({n}): integer bounds must be whole numbers, got {lo:g}, {hi:g}")
        out.append(FreeGain(names, lo, hi, log, integer))
    # each bound with the other free gains in the middle of their ranges (every constraint of the
    # built-in controllers is an interval in one gain, so the bounds decide)
    mids = {}
    for g in out:
        mids.update(g.decode(len(g.pairs) // 2 if g.pairs else _middle(g)))
    _check_admissible(cls, p, fixed, f"{where}controller", mids, shown={**fixed, **mids})
    for i, g in enumerate(out):
        if g.pairs:
            continue
        for v in (g.low, g.high):
            _check_admissible(cls, p, fixed, f"{where}gain[{i}]", {**mids, g.names[0]: v}, shown={g.names[0]: v})
    # the type as the file gave it: a registry name, or a user's 'file.py:Class' (its class has no registry name)
    return Space(ctype if isinstance(ctype, str) and ":" in ctype else cls.name, preset, fixed, tuple(out))


def _middle(g: FreeGain) -> float:
    m = math.sqrt(g.low * g.high) if g.log else 0.5 * (g.low + g.high)
    return float(round(m)) if g.integer else m
