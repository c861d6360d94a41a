"""`fleetcal export`: the trained policy as ONNX with a dynamic batch axis."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser("export", help="export the RL policy to ONNX (dynamic batch axis)")
    e.add_argument("--checkpoint", type=Path, help="policy file (default: the shipped one)")
    e.add_argument("--onnx", type=Path, required=True, help="output .onnx path")
    e.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    from fleetcal.policies.onnx_export import export_onnx
    from fleetcal.policies.policy_checkpoint import shipped_checkpoint

    ckpt = args.checkpoint or shipped_checkpoint()
    if not ckpt.is_file():
        print(f"{ckpt}: --checkpoint file not found")
        return 2
    out = export_onnx(ckpt, args.onnx)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB), input 'obs' [batch, obs_dim]")
    return 0
