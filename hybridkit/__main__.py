"""``python -m hybridkit``: the [`hybridkit`][hybridkit.command] command."""

from hybridkit.command import main

raise SystemExit(main())
