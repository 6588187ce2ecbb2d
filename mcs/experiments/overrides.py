"""``key=value`` changes of the configurations, as the command line's ``--set`` and ``--scenario`` give
them: ``python -m mcs train --set`` (a :class:`~mcs.agents.happo.config.HAPPOConfig` or a
:class:`~mcs.model.config.ScenarioConfig` field) and ``--scenario`` of ``evaluate``, ``compare``, ``render``
and ``reproduce`` (ScenarioConfig fields only). A value is parsed as JSON, else taken as a string;
``happo.`` / ``scenario.`` prefixes say which configuration, and a name that both have is refused
without one. One setting of an agent type is ``per_type.<type>.<setting>``
(``--set happo.per_type.uav.gamma=0.8``; the older ``gamma_uavs=0.8`` reads the same, see
:mod:`mcs.agents.happo.config`); two names of one setting are refused.
"""

from __future__ import annotations

import dataclasses
import json

from mcs.agents.happo import HAPPOConfig, per_type_key
from mcs.model.config import ScenarioConfig

MAPPING_EXAMPLES = {"per_type": '{"uav": {"gamma": 0.8}}', "actor_overrides": '{"cnn_channels": [4]}'}


def parse_overrides(items: list[str]) -> tuple[dict, dict]:
    """``["key=value", ...]`` -> (HAPPOConfig overrides, ScenarioConfig overrides)."""
    happo_fields = {f.name for f in dataclasses.fields(HAPPOConfig)}
    scenario_fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    tuple_fields = {name for name in happo_fields if isinstance(getattr(HAPPOConfig(), name), tuple)}
    dict_fields = {name for name in happo_fields if isinstance(getattr(HAPPOConfig(), name), dict)}
    happo, scenario = {}, {}
    settings: dict[tuple[str, str], str] = {}  # (agent type, setting) -> the name that set it
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects key=value, got {item!r}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        if key.startswith("happo."):
            target, key = "happo", key[len("happo.") :]
        elif key.startswith("scenario."):
            target, key = "scenario", key[len("scenario.") :]
        elif key in happo_fields and key in scenario_fields:
            raise ValueError(
                f"--set {key}: both a HAPPOConfig and a ScenarioConfig field; write happo.{key}=... "
                f"(the trainer's) or scenario.{key}=... (the environment's)"
            )
        else:
            target = (
                "happo"
                if key in happo_fields or _per_type_key(key)
                else "scenario"
                if key in scenario_fields
                else None
            )
        if target == "happo" and key not in happo_fields and (spelled := _per_type_key(key)):
            if settings.get(spelled, key) != key:
                raise ValueError(
                    f"--set {key}: {settings[spelled]} sets the same setting ({spelled[1]} of agent "
                    f"type {spelled[0]!r}); give one of them"
                )
            settings[spelled] = key
            happo[key] = value
        elif target == "happo" and key in happo_fields:
            if isinstance(value, str) and key in tuple_fields:
                raise ValueError(
                    f"--set {key}: a tuple is written as a JSON list, e.g. {key}='[\"user\"]' "
                    f"or {key}='[]', got {text!r}"
                )
            if isinstance(value, str) and key in dict_fields:
                raise ValueError(
                    f"--set {key}: a mapping is written as a JSON object, e.g. "
                    f"{key}='{MAPPING_EXAMPLES.get(key, '{}')}', got {text!r}"
                )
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


def _per_type_key(key: str) -> tuple[str, str] | None:
    """:func:`mcs.agents.happo.per_type_key` with the command line's prefix on its message."""
    try:
        return per_type_key(key)
    except ValueError as exc:
        raise ValueError(f"--set {str(exc).removeprefix('HAPPOConfig: ')}") from exc
