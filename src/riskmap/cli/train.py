"""`riskmap train`: the ``TrainRunConfig`` as flags, run by ``riskmap.irl.train_run``.

Every field of ``TrainConfig`` is a flag (``--epochs``, ``--model.hidden``,
``--mppi.num_samples``, ``--mppi.noise.alpha``), ``--config RUN/config.yaml`` starts from a
saved run's settings, ``--help`` lists each field's docstring and default. The flags of earlier
versions stay as aliases (``LEGACY``).
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from riskmap.cli.config import (
    LegacyFlag,
    add_dataclass,
    build_dataclass,
    config_parser,
    gather_list_flag,
    translate_legacy,
)

logger = logging.getLogger(__name__)

HELP = "train a costmap ensemble by fast MaxEnt IRL"
KINDS = ("linear", "linear_sigmoid", "resnet", "resnet_sigmoid")
"""``--model KIND`` (the alias of ``--model.kind``) takes these; ``costmaps.networks.KINDS``."""

LEGACY: tuple[LegacyFlag, ...] = (
    LegacyFlag("--model", "model.kind", applies=lambda v: v in KINDS),
    LegacyFlag("--ensemble", "model.members", type=int),
    LegacyFlag("--batch-size", "batch_size", type=int),
    LegacyFlag("--lr", "learning_rate", type=float),
    LegacyFlag("--layout", "model.layout"),
    LegacyFlag("--prior-scale", "model.prior_scale", type=float),
    LegacyFlag("--anchor", "model.anchor"),
    LegacyFlag("--bootstrap", "model.bootstrap", type=float),
    LegacyFlag(
        "--optimizer",
        "model.per_member_optimizer",
        choices=("member", "shared"),
        convert=lambda v: "true" if v == "member" else "false",
    ),
)
"""Flags of the argparse CLI, kept: ``--model KIND`` = ``--model.kind``, ``--ensemble`` =
``--model.members``, ``--batch-size`` = ``--batch_size``, ``--lr`` = ``--learning_rate``,
``--layout/--prior-scale/--anchor/--bootstrap`` = ``--model.*``, ``--optimizer member|shared`` =
``--model.per_member_optimizer true|false``; ``--val-data`` = ``--val_data``."""

EPILOG = """\
examples:
  riskmap train --data runs/demo/data/train --out runs/x --model resnet --ensemble 16 --epochs 5
  riskmap train --data D --out runs/x --mppi.num_samples 4096 --model.hidden 64
  riskmap train --config runs/x/config.yaml --out runs/y     # rerun x's settings
  riskmap train --config runs/x/config.yaml --out runs/x --epochs 10 --resume
  torchrun --nproc-per-node 2 -m riskmap.cli.main train --data D --out runs/x   # data-parallel
  riskmap train --data D --out runs/x --device cuda --loader-workers 2

aliases kept from earlier versions: --model KIND (--model.kind), --ensemble (--model.members),
--batch-size (--batch_size), --lr (--learning_rate), --val-data (--val_data), --layout,
--prior-scale, --anchor, --bootstrap (--model.*), --optimizer member|shared
(--model.per_member_optimizer true|false). mppi.horizon is always the data's horizon_steps.
"""


def add_train_command(commands: Any) -> None:
    """Register ``train``; its flags are parsed by ``train_parser`` when it runs."""
    train = commands.add_parser("train", help=HELP, add_help=False, prefix_chars="\x00")
    train.add_argument("argv", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    train.set_defaults(handler=_train)


def train_parser() -> Any:
    """The jsonargparse parser of ``riskmap train``."""
    from riskmap.data.cache import DEFAULT_CACHE_MB
    from riskmap.irl.run import TrainRunConfig
    from riskmap.irl.trainer import TrainConfig

    parser = config_parser("riskmap train", HELP + ".", EPILOG)
    docs = _field_docs(TrainRunConfig)
    parser.add_argument("--data", type=str | list[str] | None, default=None, help=docs["data"])
    parser.add_argument("--val_data", type=str | None, default=None, help=docs["val_data"])
    parser.add_argument("--out", type=str | None, default=None, help="the run's folder (required)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out (if it has begun) with the same settings",
    )
    parser.add_argument("--device", type=str, default="cpu", help=docs["device"])
    parser.add_argument("--threads", type=int | None, default=None, help=docs["threads"])
    parser.add_argument(
        "--loader_workers", "--loader-workers", type=int, default=0, help=docs["loader_workers"]
    )
    parser.add_argument(
        "--cache_mb", "--cache-mb", type=int, default=DEFAULT_CACHE_MB, help=docs["cache_mb"]
    )
    add_dataclass(parser, TrainConfig, nested_key=None)
    return parser


def parse_train(argv: Sequence[str]) -> tuple[Any, Path, bool]:
    """(``TrainRunConfig``, out, resume) from ``riskmap train`` arguments."""
    from riskmap.irl.run import MAX_ENSEMBLE_MEMBERS, TrainRunConfig
    from riskmap.irl.trainer import TrainConfig

    translated, legacy = translate_legacy("riskmap train", _older_configs(argv), LEGACY)
    translated = gather_list_flag(translated, "--data")  # --data A B: shards
    members = legacy.get("--ensemble")
    if members is not None and not 1 <= members <= MAX_ENSEMBLE_MEMBERS:
        raise ValueError(
            f"--ensemble (members E) must be an integer in [1, {MAX_ENSEMBLE_MEMBERS}], got "
            f"{members}"
        )
    parser = train_parser()
    parsed = parser.parse_args(translated)
    if parsed.data is None:
        parser.error("--data is required (a training split folder), on the line or in --config")
    if parsed.out is None:
        parser.error("--out is required (the run's folder)")
    values = parser.instantiate(parsed)
    data = [values.data] if isinstance(values.data, str) else list(values.data)
    config = TrainRunConfig(
        data=Path(data[0]) if len(data) == 1 else tuple(Path(d) for d in data),
        val_data=None if values.val_data is None else Path(values.val_data),
        train=build_dataclass(TrainConfig, values),
        device=values.device,
        threads=values.threads,
        loader_workers=values.loader_workers,
        cache_mb=values.cache_mb,
    )
    return config, Path(values.out), bool(values.resume)


def _older_configs(argv: Sequence[str]) -> list[str]:
    """argv with each ``--config`` file of an earlier version's run (its TrainConfig under
    ``train``, beside ``data``, ``seed`` and ``git_revision``) replaced by the same settings in
    this version's layout, as a YAML string (``--config`` takes a file or its text)."""
    import yaml

    from riskmap.costmaps.run_folder import RunFolder

    out = list(argv)
    for i, token in enumerate(out[:-1]):
        if token != "--config":
            continue
        path = Path(out[i + 1])
        try:
            if not path.is_file():
                continue
        except OSError:  # config text, not a file name (too long for one)
            continue
        folder = RunFolder(path.parent)
        if path.name != folder.config.name:
            continue
        recorded = folder.read_config() or {}
        if isinstance(recorded.get("train"), dict):
            settings = {"data": recorded.get("data"), **folder.train_settings()}
            out[i + 1] = yaml.safe_dump(settings, sort_keys=False)
    return out


def _train(args: argparse.Namespace) -> int:
    from riskmap.irl.run import train_run

    config, out, resume = parse_train(args.argv)
    result = train_run(
        config.train,
        config.data,
        out,
        resume=resume,
        val_data=config.val_data,
        progress=TrainBars(),
        device=config.device,
        threads=config.threads,
        loader_workers=config.loader_workers,
        cache_mb=config.cache_mb,
    )
    if not result.entries and result.rank == 0:
        print(
            f"{out}: already trained {result.epochs_done} of {result.config.epochs} epochs; "
            f"nothing to do"
        )
    return 0


class TrainBars:
    """``TrainProgress`` on the command line: a bar per epoch on stderr (``progress_bar``: tqdm
    on a terminal, plain lines otherwise), notes as logged warnings, each epoch's log entry
    printed as JSON on stdout (the result)."""

    def __init__(self) -> None:
        self.bar: Any = None

    def note(self, text: str) -> None:
        logger.warning("%s", text)

    def epoch_started(self, epoch: int, samples: int) -> None:
        from riskmap.cli.progress import progress_bar

        self.bar = progress_bar(total=samples, unit="sample", desc=f"epoch {epoch}")

    def step_done(self, step: Any) -> None:
        if self.bar is not None:
            self.bar.update(step.samples)

    def epoch_done(self, entry: dict[str, Any]) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        print(json.dumps(entry), flush=True)


def _field_docs(cls: type) -> dict[str, str]:
    """Field name -> the docstring under it (what jsonargparse shows for dataclass fields)."""
    from docstring_parser import parse_from_object

    return {p.arg_name: (p.description or "") for p in parse_from_object(cls).params}


__all__ = ["LEGACY", "TrainBars", "add_train_command", "parse_train", "train_parser"]
