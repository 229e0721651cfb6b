"""Run configuration: the schema of a run spec, and how specs are read, checked and overridden.

==============================  ==============================================================
module                          what it holds
==============================  ==============================================================
:mod:`semx.config.base`         limits, :class:`StrictModel`, :class:`PluginParams` (the base
                                of every plugin's ``Params``), :class:`CrossFieldError`, and
                                :func:`paper` / :func:`assumed`, each field's source metadata
:mod:`semx.config.schema`       the part models: scene, env, reward, detector, vlm; with
                                those of :mod:`semx.config.agentspec` (agent, phase, train)
                                and :mod:`semx.config.evalspec` (eval, :data:`PROTOCOL`)
:mod:`semx.config.runspec`      :class:`RunSpec` and the rules that span its parts
:mod:`semx.config.problems`     pydantic errors as ``file: field.path: message`` problems
:mod:`semx.config.yamlsafe`     the hardened YAML reader (and the dumper that matches it)
:mod:`semx.config.paths`        field paths, ``--set`` overrides and merging: one engine for
                                spec files, the command line, env overrides and grids
:mod:`semx.config.loading`      :func:`load_spec`, :func:`spec_from_mapping`, :func:`dump_spec`
==============================  ==============================================================

:mod:`semx.spec` is the public import path and re-exports the public names.
"""

from semx.config.base import PluginParams

__all__ = ["PluginParams"]
