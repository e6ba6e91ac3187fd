"""`exclude` rules: each a mapping of keys to values; a job that matches every key of a rule is dropped.

Keys: any choice (short or full name), `algo`, `preset`, `variant` (a label), `dataset`, `seed`. A value is
one value or a list of alternatives (for `hidden_dims`, whose value is itself a list, a list of lists).
A choice key matches only jobs of algorithms it applies to. A rule that matches no job is an error: it
almost always means a typo in a value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ablate.data.names import parse as parse_dataset
from ablate.plan.source import Path, Source
from ablate.plan.variant import Variant
from agents.choices import ALGOS, CHOICES, ChoiceError, canonical_key
from agents.presets import PRESETS
from hints import did_you_mean

if TYPE_CHECKING:
    from ablate.plan.model import SweepFile

SPECIAL_KEYS = ("algo", "preset", "variant", "dataset", "seed")


@dataclass(frozen=True)
class Rule:
    origin: Path
    special: Mapping[str, tuple]  # 'dataset' -> allowed values, ...
    choices: Mapping[str, tuple[Mapping[str, str], tuple]]  # written key -> ({algo: full key}, values)

    def matches(self, variant: Variant, dataset: str, seed: int) -> bool:
        facts = {"algo": variant.algo, "preset": variant.preset, "variant": variant.label,
                 "dataset": dataset, "seed": seed}
        for key, allowed in self.special.items():
            if not _among(facts[key], allowed):
                return False
        for full_keys, allowed in self.choices.values():
            full = full_keys.get(variant.algo)
            if full is None or not _among(variant.choices[full], allowed):
                return False
        return True


def _among(value: Any, allowed: tuple) -> bool:
    return any(value == other and type(value) is type(other) for other in allowed)


def parse_rules(sweep: SweepFile, bases: list[Variant], variants: list[Variant], source: Source) -> list[Rule]:
    return [_rule(entry, ("exclude", index), bases, variants, source)
            for index, entry in enumerate(sweep.exclude)]


def _rule(entry: Mapping[str, Any], field: Path, bases: list[Variant], variants: list[Variant],
          source: Source) -> Rule:
    if not entry:
        raise source.error(field, "is empty; a rule names at least one key, e.g. {dataset: ..., layer_norm: false}")
    special: dict[str, tuple] = {}
    choices: dict[str, tuple[Mapping[str, str], tuple]] = {}
    for key, value in entry.items():
        at = field + (key,)
        if key in SPECIAL_KEYS:
            special[key] = tuple(_special(key, value, variants, source, field, at))
            continue
        full_keys, first_error = {}, None
        for algo in dict.fromkeys(base.algo for base in bases):
            try:
                full_keys[algo] = canonical_key(algo, key)
            except ChoiceError as error:
                first_error = first_error or error
        if not full_keys:
            message = str(first_error)
            if "unknown choice" in message and not did_you_mean(key, list(CHOICES)) and did_you_mean(key, SPECIAL_KEYS):
                message = f"unknown key {key!r}{did_you_mean(key, SPECIAL_KEYS)}"
            raise source.error(field, message, at)
        values = []
        for full in dict.fromkeys(full_keys.values()):
            choice = CHOICES[full]
            alternatives = value if _is_alternatives(choice.kind, value) else [value]
            try:
                values += [choice.check(v) for v in alternatives]
            except ChoiceError as error:
                raise source.error(field, str(error), at) from None
        choices[key] = (full_keys, tuple(values))
    return Rule(field, special, choices)


def _is_alternatives(kind: type, value: Any) -> bool:
    if not isinstance(value, list):
        return False
    return kind is not list or all(isinstance(v, list) for v in value)


def _special(key: str, value: Any, variants: list[Variant], source: Source, field: Path, at: Path) -> list:
    values = value if isinstance(value, list) else [value]
    if not values:
        raise source.error(field, f"{key}: an empty list matches nothing", at)
    if key == "seed":
        bad = [v for v in values if not isinstance(v, int) or isinstance(v, bool)]
        if bad:
            raise source.error(field, f"seed must be an integer, not {bad[0]!r}", at)
        return values
    if any(not isinstance(v, str) for v in values):
        raise source.error(field, f"{key} must be a name, not {next(v for v in values if not isinstance(v, str))!r}", at)
    if key == "dataset":
        return [str(parse_dataset(v, source.where(field, at))) for v in values]
    known = {"algo": ALGOS, "preset": tuple(PRESETS), "variant": tuple(v.label for v in variants)}[key]
    for v in values:
        if v not in known:
            raise source.error(field, f"unknown {key} {v!r}{did_you_mean(v, known)}", at)
    return values
