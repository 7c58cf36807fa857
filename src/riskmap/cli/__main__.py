"""``python -m riskmap.cli ARGS`` = ``riskmap ARGS``, so ``torchrun -m riskmap.cli train ...``
starts data-parallel training."""

from riskmap.cli.main import main

raise SystemExit(main())
