"""Scenario files (TOML) -> validated objects (:mod:`.schema`) -> the numerical problem
(:mod:`.assemble`). The only package that reads scenario and gains files."""

from .schema import (
    Scenario,
    dump_scenario,
    load_scenario_file,
    packaged_scenarios,
    resolve_scenario,
    scenario_dict,
    scenario_from_dict,
    scenario_hash,
)

__all__ = ["Scenario", "dump_scenario", "load_scenario_file", "packaged_scenarios",
           "resolve_scenario", "scenario_dict", "scenario_from_dict", "scenario_hash"]
