"""``python -m slimebot ...`` is the ``slimebot`` command."""

from orchestrator.cli import main

raise SystemExit(main())
