"""Confirmatory studies, each declared once as a `Study` (`replication.studies.spec`) in its own
module and registered by name (`register_study`): the paper's CartPole claims (`cartpole`),
coverage by the agent under a stable learner (`agent_coverage`), the highway claim
(`highway`), that claim at highway-env's own budget (`highway_budget`) and what the trained
policy covers (`policy_coverage`). One path runs, publishes and verifies every one of them
(`run`, `publish`, ``make verify``); a new study is one module with one `register_study` call
and one notebook.
"""

from replication.studies.registry import (register_study, studies, study_of_notebook,
                                          study_spec, unregister_study)
from replication.studies.spec import (Endpoint, Evidence, EvidenceFile, Measure, Measured,
                                      Parameter, Study)

import importlib  # noqa: E402

MODULES = ("cartpole", "agent_coverage", "highway", "highway_budget", "policy_coverage")
"""The registered studies' modules, in registry order (each one's `register_study` call)."""
for _name in MODULES:
    importlib.import_module(f"{__name__}.{_name}")
del _name

__all__ = ["Study", "Endpoint", "Measure", "EvidenceFile", "Parameter", "Measured", "Evidence",
           "register_study", "study_spec", "studies", "study_of_notebook", "unregister_study"]
