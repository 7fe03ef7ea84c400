"""``uavexp-tune``'s search spaces: a YAML mapping of config keys to ranges or choices, one per algorithm.

``conf/tune/<algo>.yaml`` ships one per learned method (RL Zoo's ranges narrowed to this task); ``extends:
NAME`` starts a space from a shipped one. Each key is a config key; ``{low, high}`` is a range (integers when
both are integers; ``log: true`` samples it on a log scale), ``{choices: [...]}`` a list.

Example:
    >>> [p.key for p in load_space(None, "a2c")][:2]
    ['algo.kwargs.learning_rate', 'algo.kwargs.n_steps']
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from uavexp.cli import one_line
from uavexp.sim import presets


@dataclasses.dataclass(frozen=True)
class Param:
    """One key of the search space: a range (``low``, ``high``, ``log``) or a list of ``choices``."""

    key: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: Any) -> Any:
        if self.choices:
            return trial.suggest_categorical(self.key, list(self.choices))
        assert self.low is not None and self.high is not None
        if isinstance(self.low, int) and isinstance(self.high, int):
            return trial.suggest_int(self.key, self.low, self.high, log=self.log)
        return trial.suggest_float(self.key, float(self.low), float(self.high), log=self.log)

    def examples(self) -> list[Any]:
        """Values to check the key with before any trial runs."""
        return list(self.choices) if self.choices else [self.low, self.high]


def spaces() -> tuple[str, ...]:
    """The shipped search spaces, one per algorithm: the stems of ``conf/tune/*.yaml``."""
    return presets.names("tune")


def _space_text(path: str | Path | None, algo: str | None = None) -> str:
    if path is None:
        name = algo or "ppo"
        if name not in spaces():
            raise ValueError(
                f"invalid --algo {name!r}: no search space conf/tune/{name}.yaml; valid: {', '.join(spaces())}"
            )
        return resources.files("uavexp.conf").joinpath(f"tune/{name}.yaml").read_text()
    try:
        return Path(path).read_text()
    except OSError as e:
        raise ValueError(f"invalid --space {str(path)!r}: {e.strerror}") from None


def load_space(path: str | Path | None, algo: str | None = None) -> list[Param]:
    """The search space of a YAML file, or (``path`` None) the shipped ``conf/tune/<algo>.yaml`` (PPO's by default);
    ValueError names a bad entry. ``extends: NAME`` starts from the shipped space ``NAME`` (its keys first).

    >>> [p.key for p in load_space(None)][:2]
    ['algo.kwargs.learning_rate', 'algo.kwargs.n_epochs']
    >>> [p.key for p in load_space(None, "recurrent_ppo")][-1]
    'algo.kwargs.policy_kwargs.enable_critic_lstm'
    """
    text = _space_text(path, algo)
    try:
        raw = OmegaConf.to_container(OmegaConf.create(text))
    except Exception as e:  # YAML and OmegaConf parse errors
        raise ValueError(f"invalid --space {str(path)!r}: not a YAML mapping ({one_line(e)})") from None
    if not isinstance(raw, dict) or not raw:
        raise ValueError(f"invalid --space {str(path)!r}: expected a mapping of config keys to ranges or choices")
    space: list[Param] = []
    if "extends" in raw:
        parent = raw.pop("extends")
        if not isinstance(parent, str) or parent not in spaces() or parent == algo:
            raise ValueError(f"invalid search space entry 'extends': {parent!r}; valid: {', '.join(spaces())}")
        space = [p for p in load_space(None, parent) if p.key not in raw]
    for key, spec in raw.items():
        where = f"search space entry {key!r}"
        if not isinstance(spec, dict) or not (set(spec) <= {"low", "high", "log", "choices"}):
            raise ValueError(f"invalid {where}: {spec!r}; expected {{low, high[, log]}} or {{choices: [...]}}")
        if "choices" in spec:
            if set(spec) != {"choices"} or not isinstance(spec["choices"], list) or not spec["choices"]:
                raise ValueError(f"invalid {where}: choices must be a non-empty list, alone")
            space.append(Param(str(key), choices=tuple(spec["choices"])))
            continue
        low: Any  # numbers once the check below passes (mypy cannot see through all())
        high: Any
        low, high, log = spec.get("low"), spec.get("high"), spec.get("log", False)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high))
        if not numbers or not low < high or not isinstance(log, bool) or (log and low <= 0):
            raise ValueError(f"invalid {where}: {spec!r}; needs numbers low < high (low > 0 with log: true)")
        space.append(Param(str(key), low=low, high=high, log=log))
    return space
