"""`fleetcal export`: a trained model as ONNX with a dynamic batch axis (the RL policy, or
with --bank-selector the memory bank's selector)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fleetcal.cli.path_args import path_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser(
        "export", help="export the RL policy or the bank selector to ONNX (dynamic batch axis)"
    )
    e.add_argument("--checkpoint", type=path_arg, help="file to export (default: the shipped one)")
    e.add_argument(
        "--bank-selector",
        action="store_true",
        help="export rl_bank's selector (fleetcal train-bank) instead of the RL policy",
    )
    e.add_argument("--onnx", type=path_arg, required=True, help="output .onnx path")
    e.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.policies.checkpoint_check import unusable_reason

    if args.bank_selector:
        from fleetcal.policies.bank_selector import shipped_selector
        from fleetcal.policies.selector_onnx import export_selector_onnx

        ckpt, export = args.checkpoint or shipped_selector(), export_selector_onnx
    else:
        from fleetcal.policies.onnx_export import export_onnx
        from fleetcal.policies.policy_checkpoint import shipped_checkpoint

        ckpt, export = args.checkpoint or shipped_checkpoint(), export_onnx
    if Path(ckpt).is_dir():
        raise ConfigError(ckpt, "--checkpoint", "is a folder; expected a checkpoint file")
    why = unusable_reason("rl_bank" if args.bank_selector else "rl", ckpt)
    if why is not None:
        raise ConfigError(ckpt, "--checkpoint", why)
    if args.onnx.suffix.lower() != ".onnx":
        raise ConfigError(None, "--onnx", f"must end in .onnx (got {args.onnx})")
    try:
        args.onnx.parent.mkdir(parents=True, exist_ok=True)  # as render and run create theirs
    except FileExistsError:
        raise ConfigError(args.onnx.parent, "--onnx", "is a file, not a folder") from None
    except OSError as exc:
        why = f"cannot create its folder {args.onnx.parent}: {exc.strerror}"
        raise ConfigError(None, "--onnx", why) from None
    if args.onnx.is_dir():
        raise ConfigError(None, "--onnx", f"{args.onnx} is a folder; name the .onnx file to write")
    from fleetcal.cells.option_values import warn_replaced

    warn_replaced(args.onnx, "this export replaces it")
    try:
        out = export(ckpt, args.onnx)
    except OSError as exc:
        raise ConfigError(args.onnx, "--onnx", f"cannot write: {exc.strerror or exc}") from None
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB): {interface(out)}")
    return 0


def interface(path: Path) -> str:
    """The file's inputs and outputs with their shapes, read back from it: a recurrent
    selector also takes and returns its state, which a deployment must carry."""
    import onnx

    graph = onnx.load(str(path), load_external_data=False).graph

    def shape(v) -> str:
        dims = v.type.tensor_type.shape.dim
        sizes = [
            d.dim_param or (str(d.dim_value) if d.HasField("dim_value") else "?") for d in dims
        ]
        return "[" + ", ".join(sizes) + "]"

    inputs = ", ".join(f"'{v.name}' {shape(v)}" for v in graph.input)
    outputs = ", ".join(f"'{v.name}' {shape(v)}" for v in graph.output)
    return f"inputs {inputs}; outputs {outputs}"
