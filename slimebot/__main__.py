"""``python -m slimebot ...`` is the ``slimebot`` command."""

from slimebot.orchestrator.cli import main

raise SystemExit(main())
