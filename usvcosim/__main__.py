"""`python -m usvcosim ...` is the `usvcosim` command."""

from usvcosim.cli import main

raise SystemExit(main())
