"""A sweep: a base TrainConfig, the values to try, seeds, and the evaluation protocol.

Experiments define `SWEEP = SweepConfig(...)` in morpholander_jax/experiments/sweep_<name>.py:
  grid    "key=v1,v2,..." strings: every combination is tried;
  random  "key=uniform(a,b)" | "key=loguniform(a,b)" | "key=randint(a,b)" | "key=choice(v1,v2)":
          `samples` draws of all random keys together (with the sweep's `sample_seed`),
          crossed with the grid;
  seeds   each combination trains with seeds base.seed, base.seed + 1, ...
Keys are TrainConfig's dotted keys; values are parsed and validated as that field's type.
`members(sweep)` lists every member as (values, TrainConfig), in a fixed order.
"""
from __future__ import annotations

import ast
import dataclasses
import itertools
import math
import re

import numpy as np

from morpholander_jax.config import ConfigError, override, require, validate
from morpholander_jax.evaluate.protocol import Protocol
from morpholander_jax.train.config import TrainConfig

_RANDOM = re.compile(r"^(uniform|loguniform|randint|choice)\((.*)\)$")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    base: TrainConfig = TrainConfig()
    grid: tuple[str, ...] = ()
    random: tuple[str, ...] = ()
    samples: int = 1  # draws of the random keys (ignored without any)
    sample_seed: int = 0
    seeds: int = 1
    protocol: Protocol = Protocol(experiments=("even",), trials=8, video=False)
    compare_sequential: bool = False  # also train every member alone, to measure the batched speed-up

    def validate(self):
        require(self.seeds >= 1, "seeds", f"must be >= 1, got {self.seeds}")
        require(self.samples >= 1, "samples", f"must be >= 1, got {self.samples}")
        keys = [_split(s, "grid")[0] for s in self.grid] + [_split(s, "random")[0] for s in self.random]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        require(not dup, "grid", f"keys swept twice: {dup}")
        require("seed" not in keys, "grid", "sweep seeds with `seeds`, not the key 'seed'")
        members(self)  # every value parses and every member's config validates


def _split(item: str, where: str) -> tuple[str, str]:
    key, sep, values = item.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise ConfigError(f"{where}: '{item}' is not of the form key=values")
    return key.strip(), values.strip()


def _literal(text: str, where: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        raise ConfigError(f"{where}: cannot read {text!r}") from None


def grid_values(item: str) -> tuple[str, list[str]]:
    """'key=v1,v2' -> (key, ['v1', 'v2']); tuple values stay whole ('k=(1,2),(3,4)')."""
    key, text = _split(item, "grid")
    value = _literal(f"[{text}]", f"grid: {key}")
    if not value:
        raise ConfigError(f"grid: {key} has no values")
    return key, [v if isinstance(v, str) else repr(v) for v in value]


def random_values(item: str, n: int, rng: np.random.Generator) -> tuple[str, list[str]]:
    """'key=uniform(a,b)' etc. -> (key, n drawn values as text)."""
    key, text = _split(item, "random")
    m = _RANDOM.match(text)
    if not m:
        raise ConfigError(f"random: {key}={text} must be uniform(a,b), loguniform(a,b), randint(a,b) or choice(...)")
    kind, args = m.group(1), _literal(f"[{m.group(2)}]", f"random: {key}")
    if kind == "choice":
        if not args:
            raise ConfigError(f"random: {key} choice() needs values")
        return key, [repr(args[i]) if not isinstance(args[i], str) else args[i] for i in rng.integers(0, len(args), n)]
    if len(args) != 2 or not all(isinstance(a, (int, float)) for a in args) or not args[0] < args[1]:
        raise ConfigError(f"random: {key}={text} needs two numbers a < b")
    lo, hi = args
    if kind == "uniform":
        draws = rng.uniform(lo, hi, n)
    elif kind == "loguniform":
        if lo <= 0:
            raise ConfigError(f"random: {key}={text} needs a > 0")
        draws = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
    else:
        draws = rng.integers(int(lo), int(hi) + 1, n)
    return key, [repr(d.item()) for d in draws]


def combinations(sweep: SweepConfig) -> list[dict[str, str]]:
    """Every swept assignment (key -> value text), seeds not included."""
    grid = [grid_values(g) for g in sweep.grid]
    combos = [dict(zip([k for k, _ in grid], vals)) for vals in itertools.product(*[v for _, v in grid])]
    if sweep.random:
        rng = np.random.default_rng(sweep.sample_seed)
        drawn = [random_values(r, sweep.samples, rng) for r in sweep.random]
        samples = [{k: v[i] for k, v in drawn} for i in range(sweep.samples)]
        combos = [dict(c, **s) for c in combos for s in samples]
    return combos


def members(sweep: SweepConfig) -> list[tuple[dict[str, str], TrainConfig]]:
    """[(values incl. 'seed', TrainConfig)] for every combination and seed."""
    out = []
    for combo in combinations(sweep):
        try:
            cfg = override(sweep.base, [f"{k}={v}" for k, v in combo.items()])
        except ConfigError as e:
            raise ConfigError(f"grid: {e}") from None
        for s in range(sweep.seeds):
            member = dataclasses.replace(cfg, seed=sweep.base.seed + s)
            try:
                validate(member)
            except ConfigError as e:
                raise ConfigError(f"base.{e} (member {dict(combo, seed=member.seed)})") from None
            out.append((dict(combo, seed=str(member.seed)), member))
    return out
