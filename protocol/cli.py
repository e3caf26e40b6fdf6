"""``tland protocol``: the contract's tools.

    tland protocol regmap --write | --check   generate / verify pad_firmware/include/regmap.h
    tland protocol schema --out DIR            write the JSON Schema of every message
    tland protocol validate FILE [--type T]    validate a PadInfo / PadStatus JSON file
    tland protocol default-pad [--out FILE]    print (or write) the paper's default PadInfo
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from protocol import clikit
from protocol.errors import MessageValidationError
from protocol.messages import ALL_MESSAGES, default_pad_info, json_schemas, parse, sniff_model


def _schema(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, schema in json_schemas().items():
        (out / f"{name}.schema.json").write_text(json.dumps(schema, indent=2) + "\n")
    print(f"wrote {len(ALL_MESSAGES)} schemas to {out}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    path = Path(args.file)
    try:
        data = path.read_bytes()
    except OSError as exc:
        print(f"{path}: cannot read: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        model = ALL_MESSAGES[args.type] if args.type else sniff_model(data)
        msg = parse(model, data)
    except MessageValidationError as exc:
        for field, reason in exc.errors:
            print(f"{path}: {exc.model}: {field or '<root>'}: {reason}", file=sys.stderr)
        return 2
    print(f"{path}: valid {type(msg).__name__} (schema_version {msg.schema_version})")
    return 0


def _default_pad(args: argparse.Namespace) -> int:
    text = default_pad_info(pad_id=args.pad_id).model_dump_json(indent=2) + "\n"
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def _regmap(argv: list[str]) -> int:
    from protocol import regmap  # the register map and its header generator

    return int(regmap.cli(argv) or 0)


def main(argv: list[str]) -> int:
    if argv[:1] == ["regmap"]:
        return _regmap(argv[1:])
    parser = clikit.parser("tland protocol", __doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    sub.add_parser("regmap", help="generate or check pad_firmware/include/regmap.h (see regmap --help)")
    p = sub.add_parser("schema", help="write JSON Schemas of all messages")
    p.add_argument("--out", required=True, help="directory to write NAME.schema.json files into")
    p.set_defaults(func=_schema)
    p = sub.add_parser("validate", help="validate a PadInfo or PadStatus JSON file; exit 2 if invalid")
    p.add_argument("file", help="the JSON file to validate")
    p.add_argument("--type", choices=sorted(ALL_MESSAGES), help="message type (default: guessed from content)")
    p.set_defaults(func=_validate)
    p = sub.add_parser("default-pad", help="the paper's pad as PadInfo JSON")
    p.add_argument("--pad-id", default="pad-01", help="the pad id to put in the PadInfo")
    p.add_argument("--out", help="file to write (default: stdout)")
    p.set_defaults(func=_default_pad)
    args = parser.parse_args(argv)
    return int(args.func(args))
