"""Polynomial NARX terms and their clusters.

A *term* is a product of lagged signals, e.g. ``y(k-1)*x2(k-1)`` or
``x1(k-1)^2``; the constant term is ``1``. A term's *cluster*
(Aguirre & Billings 1995) keeps the signals and their total powers and drops
the lags: ``y(k-1)*y(k-2)*x3(k-1)`` belongs to Ω_{y^2 x3}.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

from workbench.narx.output_functions import derived, reach

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_FACTOR_RE = re.compile(rf"({_NAME})\(k(?:-([0-9]+))?\)(?:\^([0-9]+))?")
_CLUSTER_FACTOR_RE = re.compile(rf"({_NAME})(?:\^([0-9]+))?")


@dataclass(frozen=True, order=True)
class Factor:
    """One lagged signal raised to a power: ``signal(k-lag)^power``."""

    signal: str
    lag: int
    power: int = 1

    def __post_init__(self) -> None:
        if not re.fullmatch(_NAME, self.signal):
            raise ValueError(f"invalid signal name {self.signal!r}")
        if self.lag < 0:
            raise ValueError(f"negative lag {self.lag} for signal {self.signal!r}")
        if self.power < 1:
            raise ValueError(f"power must be >= 1, got {self.power} for {self.signal!r}")

    def __str__(self) -> str:
        lag = "k" if self.lag == 0 else f"k-{self.lag}"
        pw = f"^{self.power}" if self.power > 1 else ""
        return f"{self.signal}({lag}){pw}"


@dataclass(frozen=True, order=True)
class Cluster:
    """Signals with total powers, lags dropped; ``()`` is the constant cluster Ω_0."""

    powers: tuple[tuple[str, int], ...]

    @property
    def degree(self) -> int:
        """Total degree of the cluster's monomial."""
        return sum(p for _, p in self.powers)

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals of the cluster, in canonical order."""
        return tuple(s for s, _ in self.powers)

    def power_of(self, signal: str) -> int:
        """The power of ``signal`` in the cluster (0 when absent)."""
        return dict(self.powers).get(signal, 0)

    def __str__(self) -> str:
        if not self.powers:
            return "1"
        return "*".join(s if p == 1 else f"{s}^{p}" for s, p in self.powers)

    @classmethod
    def parse(cls, text: str) -> Cluster:
        """Parse ``"y*x2*x3"``, ``"x1^2"`` or ``"1"``."""
        if not isinstance(text, str):
            raise ValueError(f"cluster must be a string, got {type(text).__name__}")
        s = text.replace(" ", "")
        if s in ("1", ""):
            return cls(())
        acc: dict[str, int] = {}
        for part in s.split("*"):
            m = _CLUSTER_FACTOR_RE.fullmatch(part)
            if not m:
                raise ValueError(f"malformed cluster factor {part!r} in {text!r}")
            acc[m.group(1)] = acc.get(m.group(1), 0) + int(m.group(2) or 1)
        return cls(tuple(sorted(acc.items(), key=lambda kv: _signal_key(kv[0]))))


def _signal_key(signal: str) -> tuple:
    """Order signals: output-like ``y`` first, then inputs by name, residual ``e`` last."""
    rank = {"y": 0, "e": 2}.get(signal, 1)
    m = re.fullmatch(r"([A-Za-z_]+)(\d*)", signal)
    if m:
        return (rank, m.group(1), int(m.group(2) or 0), signal)
    return (rank, signal, 0, signal)


@dataclass(frozen=True)
class Term:
    """A monomial of lagged signals, canonical (factors sorted, equal factors merged).

    ``Term(())`` is the constant. Hashable and ordered by its string form.
    """

    factors: tuple[Factor, ...] = ()

    def __post_init__(self) -> None:
        merged: dict[tuple[str, int], int] = {}
        for f in self.factors:
            if not isinstance(f, Factor):
                raise ValueError(f"term factors must be Factor, got {f!r}")
            merged[(f.signal, f.lag)] = merged.get((f.signal, f.lag), 0) + f.power
        canon = tuple(
            Factor(s, lag, p)
            for (s, lag), p in sorted(merged.items(), key=lambda kv: (_signal_key(kv[0][0]), kv[0][1]))
        )
        object.__setattr__(self, "factors", canon)

    # -- construction -----------------------------------------------------
    @classmethod
    def parse(cls, text: str) -> Term:
        """Parse ``"y(k-1)*x2(k-1)"``, ``"x1(k-2)^2"``, ``"1"``; malformed text -> ValueError."""
        if not isinstance(text, str):
            raise ValueError(f"term must be a string, got {type(text).__name__}")
        s = text.replace(" ", "")
        if s == "1":
            return cls(())
        if not s:
            raise ValueError("empty term string")
        factors = []
        for part in s.split("*"):
            m = _FACTOR_RE.fullmatch(part)
            if not m:
                raise ValueError(f"malformed factor {part!r} in term {text!r} (expected e.g. 'y(k-1)' or 'x1(k-2)^2')")
            power = int(m.group(3) or 1)
            if power < 1:
                raise ValueError(f"power must be >= 1 in factor {part!r} of {text!r}")
            factors.append(Factor(m.group(1), int(m.group(2) or 0), power))
        return cls(tuple(factors))

    @classmethod
    def of(cls, *pairs: tuple[str, int]) -> Term:
        """``Term.of(("y", 1), ("x2", 1))`` -> ``y(k-1)*x2(k-1)``."""
        return cls(tuple(Factor(s, lag) for s, lag in pairs))

    # -- properties -------------------------------------------------------
    @property
    def is_constant(self) -> bool:
        """True for the constant term ``1``."""
        return not self.factors

    @property
    def degree(self) -> int:
        """Total degree (sum of the factors' powers)."""
        return sum(f.power for f in self.factors)

    @property
    def max_lag(self) -> int:
        """How far back the term reads its signals: the largest lag, plus one for a factor of the output's
        increments (``sign_dy(k-i)`` reads y(k-i-1); docs/design.md, "Output-driven hysteresis")."""
        return max((reach(f.signal, f.lag) for f in self.factors), default=0)

    @property
    def signals(self) -> frozenset[str]:
        """The signals the term contains."""
        return frozenset(f.signal for f in self.factors)

    @property
    def cluster(self) -> Cluster:
        """The term's cluster: its signals with their powers, lags dropped (Martins & Aguirre 2016, sec. 2)."""
        acc: dict[str, int] = {}
        for f in self.factors:
            acc[f.signal] = acc.get(f.signal, 0) + f.power
        return Cluster(tuple(sorted(acc.items(), key=lambda kv: _signal_key(kv[0]))))

    @property
    def unit_delayed(self) -> bool:
        """All factors at lag 1 (the paper's restriction in section 4.2)."""
        return all(f.lag == 1 for f in self.factors)

    def power_of(self, signal: str) -> int:
        """The total power of ``signal`` in the term (0 when absent)."""
        return sum(f.power for f in self.factors if f.signal == signal)

    def without(self, signals: Iterable[str]) -> Term:
        """The term with every factor of ``signals`` removed."""
        drop = set(signals)
        return Term(tuple(f for f in self.factors if f.signal not in drop))

    def only(self, signals: Iterable[str]) -> Term:
        """The term restricted to the factors of ``signals``."""
        keep = set(signals)
        return Term(tuple(f for f in self.factors if f.signal in keep))

    def __mul__(self, other: Term) -> Term:
        return Term(self.factors + other.factors)

    def __str__(self) -> str:
        return "*".join(str(f) for f in self.factors) if self.factors else "1"

    def __repr__(self) -> str:
        return f"Term.parse({str(self)!r})"

    def __lt__(self, other: Term) -> bool:
        return (self.degree, str(self)) < (other.degree, str(other))

    def latex(self) -> str:
        """The term in LaTeX (``y(k-1)x_{2}(k-1)^{2}``)."""
        if not self.factors:
            return "1"
        parts = []
        for f in self.factors:
            lag = "k" if f.lag == 0 else f"k-{f.lag}"
            d = derived(f.signal)
            if d is not None:  # sign(Δy_{k-1}), |Δy_{k-1}|
                inc = f"\\Delta {d[1]}_{{{lag}}}"
                s = f"\\operatorname{{sign}}({inc})" if d[0] == "sign" else f"|{inc}|"
                parts.append(f"{s}^{{{f.power}}}" if f.power > 1 else s)
                continue
            m = re.fullmatch(r"([A-Za-z_]+?)(\d+)", f.signal)
            s = f"{m.group(1)}_{{{m.group(2)},{lag}}}" if m else f"{f.signal}_{{{lag}}}"
            parts.append(f"{s}^{{{f.power}}}" if f.power > 1 else s)
        return " ".join(parts)


def parse_terms(texts: Iterable[str]) -> list[Term]:
    """Parse several term strings; duplicates -> ValueError naming the repeated term."""
    out: list[Term] = []
    seen: set[Term] = set()
    for t in texts:
        term = Term.parse(t)
        if term in seen:
            raise ValueError(f"duplicate term {str(term)!r}")
        seen.add(term)
        out.append(term)
    return out
