"""``key=value`` changes of the configurations, as the command line's ``--set`` and ``--scenario`` give
them: ``python -m mcs train --set`` (a :class:`~mcs.agents.happo.HAPPOConfig` or a
:class:`~mcs.model.config.ScenarioConfig` field) and ``--scenario`` of ``evaluate``, ``compare``, ``render``
and ``reproduce`` (ScenarioConfig fields only). A value is parsed as JSON, else taken as a string;
``happo.`` / ``scenario.`` prefixes say which configuration, and a name that both have is refused
without one.
"""

from __future__ import annotations

import dataclasses
import json

from mcs.agents.happo import HAPPOConfig
from mcs.model.config import ScenarioConfig


def parse_overrides(items: list[str]) -> tuple[dict, dict]:
    """``["key=value", ...]`` -> (HAPPOConfig overrides, ScenarioConfig overrides)."""
    happo_fields = {f.name for f in dataclasses.fields(HAPPOConfig)}
    scenario_fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    tuple_fields = {name for name in happo_fields if isinstance(getattr(HAPPOConfig(), name), tuple)}
    happo, scenario = {}, {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects key=value, got {item!r}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        if key.startswith("happo."):
            target, key = "happo", key[len("happo."):]
        elif key.startswith("scenario."):
            target, key = "scenario", key[len("scenario."):]
        elif key in happo_fields and key in scenario_fields:
            raise ValueError(f"--set {key}: both a HAPPOConfig and a ScenarioConfig field; write happo.{key}=... "
                             f"(the trainer's) or scenario.{key}=... (the environment's)")
        else:
            target = "happo" if key in happo_fields else "scenario" if key in scenario_fields else None
        if target == "happo" and key in happo_fields:
            if isinstance(value, str) and key in tuple_fields:
                raise ValueError(f"--set {key}: a tuple is written as a JSON list, e.g. {key}='[\"user\"]' "
                                 f"or {key}='[]', got {text!r}")
            happo[key] = value
        elif target == "scenario" and key in scenario_fields:
            scenario[key] = tuple(value) if isinstance(value, list) else value
        else:
            raise ValueError(f"--set {key}: not a HAPPOConfig or ScenarioConfig field")
    return happo, scenario


def parse_scenario(items: list[str]) -> dict:
    """``["key=value", ...]`` of ScenarioConfig fields only (``--scenario``)."""
    _, scenario = parse_overrides([f"scenario.{item}" if "=" in item else item for item in items])
    return scenario
