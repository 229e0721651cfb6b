"""Run specs: the whole, strict description of a semx run.

A :class:`RunSpec` is built from parts (scene, env, reward, detector, vlm, agent, curriculum,
train, eval). Every model forbids unknown keys, every field has a description and a default, and
ranges are checked. Plugin params travel as plain mappings: the plugin validates them against its
own ``Params`` model (a :class:`PluginParams`) when it is loaded, and the error then names the
plugin.

Specs are YAML files: :func:`load_spec` reads one, :func:`dump_spec` writes the fully resolved
spec back, so a run folder records exactly what ran. :func:`apply_overrides` lays ``--set``
overrides on a spec mapping.

This module is the public import path; the code lives in :mod:`semx.config`, one module per
concern (schema, problems, the YAML reader, field paths and overrides, loading).
"""

from __future__ import annotations

# names this module held before its code moved to semx.config, kept importable from it
import errno  # noqa: F401
import hashlib  # noqa: F401
import json  # noqa: F401
import re  # noqa: F401
from dataclasses import dataclass  # noqa: F401
from pathlib import Path  # noqa: F401
from typing import Annotated, Any, Literal, Mapping, Sequence, Union  # noqa: F401

import yaml  # noqa: F401
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator  # noqa: F401

from semx.config.base import (
    MAX_BUFFER,
    MAX_HIDDEN,
    MAX_HIDDEN_LAYERS,
    MAX_LIST,
    MAX_NAME,
    MAX_PARAM_STRING,
    MAX_PATH,
    MAX_PLUGIN_NAME,
    MAX_SEED,
    MAX_STEPS,
    MAX_WEIGHT,
    CrossFieldError,
    FieldProblem,
    FieldSource,
    HiddenSizes,
    Name,
    PluginName,
    PluginParams,
    SceneSelector,
    Selector,
    StrictModel,
    Weight,
    assumed,
    field_source,
    paper,
)
from semx.config.loading import dump_spec, json_schema, load_spec, quickstart_path, spec_from_mapping
from semx.config.paths import apply_overrides, merge, parse_overrides, set_path, split_path
from semx.config.problems import problems_from_validation
from semx.config.runspec import SECRET_PARAM_NAMES, RunSpec, cross_field_problems, run_problems, secret_param_problems
from semx.config.schema import (
    PROTOCOL,
    AgentSpec,
    BaselineSpec,
    CacheSpec,
    DetectorSpec,
    DomainRandomizationSpec,
    EnvSettings,
    EnvSpec,
    EvalSpec,
    LayerSpec,
    NoiseSpec,
    PhaseSpec,
    Protocol,
    RewardSpec,
    SceneSpec,
    TrainSpec,
    VlmSpec,
    worker_count,
)
from semx.config.yamlsafe import (
    MAX_NUMBER_CHARS,
    MAX_SPEC_BYTES,
    MAX_SPEC_DEPTH,
    MAX_SPEC_VALUES,
    YamlRefused,
    parse_text,
    parse_yaml,
    read_yaml,
)
from semx.errors import Problem, SpecError, did_you_mean

__all__ = [
    "MAX_BUFFER", "MAX_HIDDEN", "MAX_HIDDEN_LAYERS", "MAX_LIST", "MAX_NAME", "MAX_NUMBER_CHARS", "MAX_PARAM_STRING",
    "MAX_PATH", "MAX_PLUGIN_NAME", "MAX_SEED", "MAX_SPEC_BYTES", "MAX_SPEC_DEPTH", "MAX_SPEC_VALUES", "MAX_STEPS",
    "MAX_WEIGHT", "PROTOCOL", "SECRET_PARAM_NAMES", "AgentSpec", "BaselineSpec", "CacheSpec", "CrossFieldError",
    "DetectorSpec", "DomainRandomizationSpec", "EnvSettings", "EnvSpec", "EvalSpec", "FieldProblem", "FieldSource", "HiddenSizes",
    "LayerSpec", "Name", "NoiseSpec", "PhaseSpec", "PluginName", "PluginParams", "Problem", "Protocol",
    "RewardSpec", "RunSpec", "SceneSelector", "SceneSpec", "Selector", "SpecError", "StrictModel", "TrainSpec",
    "VlmSpec", "Weight", "YamlRefused", "apply_overrides", "assumed", "cross_field_problems", "did_you_mean", "dump_spec",
    "field_source", "json_schema", "load_spec", "merge", "paper", "parse_overrides", "parse_text", "parse_yaml", "problems_from_validation",
    "quickstart_path", "read_yaml", "run_problems", "secret_param_problems", "set_path", "spec_from_mapping",
    "split_path", "worker_count",
]
