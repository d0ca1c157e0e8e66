"""Studies by name, in the idiom of the other registries (`replication.experiment.registries`):
`register_study` adds one, `study_spec` finds one (a ValueError names the registered ones),
`studies` lists them, `study_of_notebook` finds the study a notebook measures."""

from __future__ import annotations

from replication.studies.spec import Study
from replication.validation import Registry

__all__ = ["register_study", "study_spec", "studies", "study_of_notebook", "unregister_study"]

_STUDIES = Registry("study")


def register_study(study: Study) -> Study:
    """Make `study` known by its name (once); returns it.

    Example:

        >>> import dataclasses
        >>> from replication.studies import register_study, studies, study_spec, unregister_study
        >>> _ = register_study(dataclasses.replace(study_spec("cartpole"), name="my-study", notebook=None))
        >>> "my-study" in studies()
        True
        >>> unregister_study("my-study")
    """
    _STUDIES.add(study.name, study)
    return study


def unregister_study(name: str) -> None:
    """Forget the study `name` (a test's toy study).

    Example:

        >>> from replication.studies import studies, unregister_study
        >>> unregister_study("no-such-study")  # forgets nothing, says nothing
        >>> len(studies()) >= 4
        True
    """
    _STUDIES.pop(name, None)


def study_spec(name: str) -> Study:
    """The registered study `name`.

    Example:

        >>> from replication.studies import study_spec
        >>> study_spec("highway").question[:36]
        'On highway-env, does coverage maximi'
    """
    return _STUDIES.lookup(name)


def studies() -> tuple[str, ...]:
    """Every registered study's name, in registration order.

    Example:

        >>> from replication.studies import studies
        >>> studies()[:3]
        ('cartpole', 'agent_coverage', 'highway')
    """
    return _STUDIES.names()


def study_of_notebook(notebook: str) -> Study | None:
    """The study whose `Study.notebook` is `notebook` (its stem), or None.

    Example:

        >>> from replication.studies import study_of_notebook
        >>> study_of_notebook("05_verdict").name
        'cartpole'
    """
    found = [s for s in _STUDIES.values() if s.notebook == notebook]
    return found[0] if found else None
