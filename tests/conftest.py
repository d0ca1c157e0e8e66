"""Import `replication` before any test module imports numpy or torch, so that its code-path
pinning (`replication.experiment.codepaths`) is in effect for a bare ``pytest`` too, not only ``make test``."""

import replication  # noqa: F401
