"""A study's folder, written by one path for every study: its evidence first, then its table,
sentences and rows computed back from that evidence alone (`rebuild`), so what a notebook
publishes is by construction what ``make verify`` rebuilds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from replication.analysis.effects import Effect, Equivalence, as_dicts
from replication.experiment.provenance import atomic_write, write_json
import replication.studies.evidence as files
import replication.studies.render as render
from replication.studies.rows import equivalence_rows, field_rows, rows
from replication.studies.run import per_seed
from replication.studies.spec import Evidence, Measured, Study

__all__ = ["Report", "report", "rebuild", "write_report", "publish", "provenance", "main", "TABLE",
           "PLAIN", "ROWS"]

TABLE, PLAIN, FIELD, ROWS = "table", "plain", "field", "rows"
"""The stems of a study's table (``.md``), plain sentences (``.md``), the field's statistics
(``.md``: IQM and probability of improvement, exploratory) and rows (``.json``)."""


@dataclass(frozen=True)
class Report:
    """Everything a study's evidence says: its rows, its equivalence tests, its texts."""

    evidence: Evidence
    rows: list[Effect]
    equivalence: list[Equivalence]
    texts: dict[str, str]
    """file stem -> markdown: `TABLE`, `PLAIN`, `FIELD` and the study's own `Study.texts`, each headed
    "smoke scale, not evidence" away from the fixed settings (`render.smoke_label`)."""

    @property
    def smoke(self) -> bool:
        """Whether these rows come from settings other than the study as fixed."""
        return not self.evidence.study.is_fixed(self.evidence.settings)


def report(evidence: Evidence) -> Report:
    """The rows, tests and texts of `evidence`."""
    study, effect_rows = evidence.study, rows(evidence)
    equivalence = equivalence_rows(evidence)
    label = render.smoke_label(evidence)
    texts = {TABLE: render.table(effect_rows, equivalence, evidence),
             PLAIN: study.plain(effect_rows, equivalence, evidence),
             FIELD: render.field_table(field_rows(evidence)),
             **study.texts(effect_rows, equivalence, evidence)}
    return Report(evidence, effect_rows, equivalence, {k: label + v for k, v in texts.items()})


def rebuild(figures_dir: str | Path, study: Study) -> Report:
    """`study`'s report computed from the evidence committed under `figures_dir` alone."""
    return report(files.read(figures_dir, study))


def provenance(study: Study, settings: Any, parameters: dict[str, Any]) -> dict[str, Any]:
    """What every file of a study's folder records of the run that wrote it."""
    return {"study": study.name, "notebook": study.notebook, "parameters": parameters,
            "confirmatory": study.is_fixed(settings),
            "train_config_hashes": {m: settings.train_config(m).hash for m in study.methods}}


def write_report(figures_dir: str | Path, study: Study) -> Report:
    """Rebuild `study`'s report from the evidence under `figures_dir` and write its texts and
    rows there (the rows file records the evidence's own provenance): how a change of wording
    reaches the committed tables without a run."""
    done = rebuild(figures_dir, study)
    where = files.folder(figures_dir, study)
    for name, text in done.texts.items():
        atomic_write(where / f"{name}.md", lambda tmp, t=text: Path(tmp).write_text(t))
    meta = {k: v for k, v in done.evidence.provenance.items()
            if k not in ("table", "git_commit", "git_dirty", "machine")}
    write_json(where / f"{ROWS}.json", {**meta, "rows": as_dicts(done.rows),
                                        "equivalence": as_dicts(done.equivalence)})
    return done


def publish(measured: Measured, figures_dir: str | Path, parameters: dict[str, Any]) -> Report:
    """Write `measured`'s evidence into its study's folder under `figures_dir`, then its table,
    sentences and rows rebuilt from that evidence alone (`write_report`); returns them."""
    meta = provenance(measured.study, measured.settings, parameters)
    files.write(figures_dir, measured, per_seed(measured), meta)
    return write_report(figures_dir, measured.study)


def main(argv: list[str] | None = None) -> None:
    """``python -m replication.studies.publish [NAME ...]``: every (or each named) study's texts
    and rows rewritten from its committed evidence, nothing run."""
    import sys

    from replication.experiment.paths import FIGURES
    from replication.studies.registry import studies, study_spec

    for name in (argv if argv is not None else sys.argv[1:]) or studies():
        done = write_report(FIGURES, study_spec(name))
        print(f"{name}: {', '.join(sorted(done.texts))} and {ROWS}.json rewritten from "
              f"{files.folder(FIGURES, done.evidence.study).relative_to(FIGURES.parent)}")


if __name__ == "__main__":
    main()
