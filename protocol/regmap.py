"""The pad firmware's Modbus register map, read from ``protocol/registers.toml``.

The TOML is the only source; this module turns it into typed :class:`Register` objects,
converts raw 16-bit words to engineering values and back, and generates the C header
``pad_firmware/include/regmap.h`` (``tland protocol regmap --write | --check``).

Conventions (the TOML's header says the same):

* Names are unique across both tables. Per-channel registers are expanded to
  ``"ch{n}.{name}"`` (``ch0`` = ArUco plate, ``ch1``..``ch3`` = blobs), globals keep their
  plain name: ``rm.input("ch0.face_temp_c")``, ``rm.holding("power_limit_w")``.
* ``value = raw * scale`` in ``unit``; the name ends with the unit (``face_temp_c`` in degC).
* ``u32`` spans two registers, high word at the lower address.
* A raw word equal to ``invalid`` decodes to ``nan``.
* Blocks marked ``sim_only`` exist only in padfw-sim (the host build).

Public API::

    rm = load_register_map()                      # cached
    rm.input("ch0.face_temp_c") -> Register       # raises RegisterMapError if unknown
    rm.holding("power_limit_w") -> Register
    rm.get(name) -> Register                      # either table
    rm.status_block -> Block                      # .start, .length: one FC 04 request
    rm.block(name) -> Block; rm.blocks -> tuple[Block, ...]
    rm.decode_block("input", start, raw) -> dict[str, float | int]
    rm.encode("power_limit_w", 5.0) -> [5000]
    rm.decode_faults(bits) -> list[str]; rm.encode_faults(names) -> int
    rm.enum_value("mode", "contrast") -> 1; rm.enum_name("mode", 1) -> "contrast"
    decode_faults(bits) -> list[str]               # module-level shortcut
    generate_header(rm) -> str
    cli(argv) -> int                               # tland protocol regmap --write | --check
"""

from __future__ import annotations

import enum
import functools
import math
import sys
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from protocol.errors import RegisterMapError

__all__ = [
    "Access",
    "Block",
    "HEADER_PATH",
    "REGISTERS_TOML",
    "RegType",
    "Register",
    "RegisterMap",
    "Table",
    "cli",
    "decode_faults",
    "generate_header",
    "load_register_map",
]

REGISTERS_TOML = Path(__file__).with_name("registers.toml")
# Only meaningful in a source checkout (the header is not shipped in the wheel).
HEADER_PATH = Path(__file__).resolve().parent.parent / "pad_firmware" / "include" / "regmap.h"

MAX_ADDRESS = 0xFFFF


class Table(enum.Enum):
    INPUT = "input"
    HOLDING = "holding"


class RegType(enum.Enum):
    U16 = "u16"
    I16 = "i16"
    U32 = "u32"

    @property
    def words(self) -> int:
        return 2 if self is RegType.U32 else 1

    @property
    def raw_min(self) -> int:
        return -0x8000 if self is RegType.I16 else 0

    @property
    def raw_max(self) -> int:
        return {RegType.U16: 0xFFFF, RegType.I16: 0x7FFF, RegType.U32: 0xFFFFFFFF}[self]


class Access(enum.Enum):
    READ = "r"
    READ_WRITE = "rw"
    WRITE = "w"


@dataclass(frozen=True, kw_only=True)
class Block:
    """A contiguous address range of one table (reads inside it never raise exception 02)."""

    name: str
    table: Table
    start: int
    length: int
    description: str
    sim_only: bool = False
    channel_base: int | None = None
    channel_stride: int | None = None

    @property
    def end(self) -> int:
        """One past the last address."""
        return self.start + self.length

    def contains(self, address: int, words: int = 1) -> bool:
        return self.start <= address and address + words <= self.end


@dataclass(frozen=True, kw_only=True)
class Register:
    """One register (or a u32 register pair), expanded for its channel."""

    name: str  # "ch0.face_temp_c" or "total_power_w"
    base_name: str  # "face_temp_c"
    channel: int | None
    table: Table
    block: str
    address: int
    type: RegType
    scale: float
    unit: str
    min: float
    max: float
    access: Access
    description: str
    default: float | None = None
    invalid_raw: int | None = None
    bits: str | None = None  # name of the bit table for bitfields
    enum: str | None = None  # name of the enum for enums
    offset: int | None = None  # inside the channel slot, for per-channel registers
    sim_only: bool = False

    @property
    def words(self) -> int:
        return self.type.words

    @property
    def is_integer(self) -> bool:
        return self.scale == 1

    @property
    def raw_min(self) -> int:
        return self._to_raw_unchecked(self.min)

    @property
    def raw_max(self) -> int:
        return self._to_raw_unchecked(self.max)

    def _to_raw_unchecked(self, value: float) -> int:
        return int(round(value / self.scale))

    def to_raw(self, value: float) -> int:
        """Engineering value -> raw integer (signed for i16), checked against ``range``."""
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, (int, float)) or (isinstance(value, float) and not math.isfinite(value)):
            raise RegisterMapError(f"{self.name}: value must be a finite number, got {value!r}")
        raw = self._to_raw_unchecked(value)
        if not self.raw_min <= raw <= self.raw_max:
            raise RegisterMapError(
                f"{self.name}: {value!r} {self.unit} is outside its range [{self.min}, {self.max}]"
            )
        return raw

    def from_raw(self, raw: int) -> float | int:
        """Raw integer (already sign-converted) -> engineering value (nan if ``invalid``)."""
        if self.invalid_raw is not None and raw == self.invalid_raw:
            return math.nan
        if self.is_integer:
            return raw
        return raw * self.scale

    def encode(self, value: float) -> list[int]:
        """Engineering value -> list of 16-bit words as they go on the wire."""
        raw = self.to_raw(value)
        if self.type is RegType.U32:
            return [(raw >> 16) & 0xFFFF, raw & 0xFFFF]
        return [raw & 0xFFFF]

    def decode(self, words: Sequence[int]) -> float | int:
        """Words as read from the wire -> engineering value."""
        if len(words) != self.words:
            raise RegisterMapError(f"{self.name}: needs {self.words} word(s), got {len(words)}")
        for w in words:
            if not 0 <= int(w) <= 0xFFFF:
                raise RegisterMapError(f"{self.name}: word {w!r} is not a 16-bit value")
        if self.type is RegType.U32:
            raw = (int(words[0]) << 16) | int(words[1])
        elif self.type is RegType.I16:
            raw = int(words[0]) - 0x10000 if words[0] & 0x8000 else int(words[0])
        else:
            raw = int(words[0])
        return self.from_raw(raw)


@dataclass(frozen=True, kw_only=True)
class BitDef:
    name: str
    bit: int
    description: str


@dataclass(frozen=True, kw_only=True)
class EnumDef:
    name: str
    values: Mapping[str, int]
    descriptions: Mapping[str, str]


@dataclass(frozen=True, kw_only=True)
class RegisterMap:
    """The whole map. Build with :func:`load_register_map`."""

    version: int
    channels: int
    channel_names: tuple[str, ...]
    default_unit_address: int
    blocks: tuple[Block, ...]
    registers: tuple[Register, ...]
    bit_tables: Mapping[str, tuple[BitDef, ...]]
    enums: Mapping[str, EnumDef]
    status_block_name: str
    _by_name: Mapping[str, Register] = field(repr=False, compare=False)

    # ---- lookup -----------------------------------------------------------------------------
    def get(self, name: str) -> Register:
        try:
            return self._by_name[name]
        except KeyError:
            raise RegisterMapError(f"no register named {name!r}") from None

    def input(self, name: str) -> Register:
        reg = self.get(name)
        if reg.table is not Table.INPUT:
            raise RegisterMapError(f"{name!r} is a holding register, not an input register")
        return reg

    def holding(self, name: str) -> Register:
        reg = self.get(name)
        if reg.table is not Table.HOLDING:
            raise RegisterMapError(f"{name!r} is an input register, not a holding register")
        return reg

    def table(self, table: Table | str) -> tuple[Register, ...]:
        t = _table(table)
        return tuple(r for r in self.registers if r.table is t)

    def block(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise RegisterMapError(f"no block named {name!r}")

    @property
    def status_block(self) -> Block:
        return self.block(self.status_block_name)

    def channel_name(self, name: str, channel: int) -> str:
        """``channel_name("face_temp_c", 2) -> "ch2.face_temp_c"`` (checked)."""
        full = f"ch{channel}.{name}"
        self.get(full)
        return full

    def is_mapped(self, table: Table | str, address: int, count: int = 1) -> bool:
        t = _table(table)
        return any(b.table is t and b.contains(address, count) for b in self.blocks)

    # ---- values -----------------------------------------------------------------------------
    def encode(self, name: str, value: float) -> list[int]:
        return self.get(name).encode(value)

    def decode(self, name: str, words: Sequence[int]) -> float | int:
        return self.get(name).decode(words)

    def decode_block(self, table: Table | str, start: int, raw: Sequence[int]) -> dict[str, float | int]:
        """Decode every register wholly inside ``raw`` (read from ``start``) into a dict
        name -> engineering value. Registers cut by the edges of ``raw`` are left out."""
        t = _table(table)
        end = start + len(raw)
        out: dict[str, float | int] = {}
        for reg in self.registers:
            if reg.table is t and start <= reg.address and reg.address + reg.words <= end:
                i = reg.address - start
                out[reg.name] = reg.decode(raw[i : i + reg.words])
        return out

    def bits(self, table_name: str = "faults") -> tuple[BitDef, ...]:
        try:
            return self.bit_tables[table_name]
        except KeyError:
            raise RegisterMapError(f"no bit table named {table_name!r}") from None

    def decode_faults(self, bits: int, table_name: str = "faults") -> list[str]:
        """Bit names set in ``bits``, lowest bit first; undefined bits as ``"bit<n>"``."""
        defs = {d.bit: d.name for d in self.bits(table_name)}
        return [defs.get(i, f"bit{i}") for i in range(16) if bits >> i & 1]

    def encode_faults(self, names: Iterable[str], table_name: str = "faults") -> int:
        defs = {d.name: d.bit for d in self.bits(table_name)}
        value = 0
        for n in names:
            if n not in defs:
                raise RegisterMapError(f"{table_name}: no bit named {n!r}")
            value |= 1 << defs[n]
        return value

    def enum_value(self, enum_name: str, member: str) -> int:
        e = self._enum(enum_name)
        if member not in e.values:
            raise RegisterMapError(f"enum {enum_name}: no member {member!r}")
        return e.values[member]

    def enum_name(self, enum_name: str, value: int) -> str:
        e = self._enum(enum_name)
        for k, v in e.values.items():
            if v == value:
                return k
        raise RegisterMapError(f"enum {enum_name}: no member with value {value!r}")

    def _enum(self, enum_name: str) -> EnumDef:
        try:
            return self.enums[enum_name]
        except KeyError:
            raise RegisterMapError(f"no enum named {enum_name!r}") from None


def _table(table: Table | str) -> Table:
    if isinstance(table, Table):
        return table
    try:
        return Table(table)
    except ValueError:
        raise RegisterMapError(f"table must be 'input' or 'holding', got {table!r}") from None


# ---- loading ---------------------------------------------------------------------------------
def _need(d: Mapping, key: str, where: str, kind: type | tuple[type, ...]):
    if key not in d:
        raise RegisterMapError(f"registers.toml: {where}.{key} is missing")
    value = d[key]
    if isinstance(value, bool) and kind is not bool or not isinstance(value, kind):
        raise RegisterMapError(f"registers.toml: {where}.{key} has the wrong type: {value!r}")
    return value


def _parse_bits(doc: Mapping, key: str) -> tuple[BitDef, ...]:
    table = doc.get(key, {})
    defs = []
    for name, spec in table.items():
        where = f"{key}.{name}"
        bit = _need(spec, "bit", where, int)
        if not 0 <= bit <= 15:
            raise RegisterMapError(f"registers.toml: {where}.bit must be 0..15, got {bit}")
        defs.append(BitDef(name=name, bit=bit, description=_need(spec, "description", where, str)))
    if len({d.bit for d in defs}) != len(defs):
        raise RegisterMapError(f"registers.toml: {key}: two names share a bit")
    return tuple(sorted(defs, key=lambda d: d.bit))


def parse_register_map(doc: Mapping) -> RegisterMap:
    """Validate a parsed TOML document and expand it. Raises :class:`RegisterMapError`."""
    meta = _need(doc, "map", "<root>", dict)
    version = _need(meta, "version", "map", int)
    channels = _need(meta, "channels", "map", int)
    channel_names = tuple(_need(meta, "channel_names", "map", list))
    if len(channel_names) != channels:
        raise RegisterMapError("registers.toml: map.channel_names must list map.channels names")
    if _need(meta, "word_order", "map", str) != "big":
        raise RegisterMapError("registers.toml: map.word_order must be 'big'")
    unit_address = _need(meta, "default_unit_address", "map", int)

    bit_tables = {k: _parse_bits(doc, k) for k in ("faults", "sim_faults")}
    enums: dict[str, EnumDef] = {}
    for ename, members in doc.get("enums", {}).items():
        values = {m: _need(s, "value", f"enums.{ename}.{m}", int) for m, s in members.items()}
        descs = {m: _need(s, "description", f"enums.{ename}.{m}", str) for m, s in members.items()}
        if len(set(values.values())) != len(values):
            raise RegisterMapError(f"registers.toml: enums.{ename}: two members share a value")
        enums[ename] = EnumDef(name=ename, values=values, descriptions=descs)

    blocks: list[Block] = []
    for i, b in enumerate(_need(doc, "blocks", "<root>", list)):
        where = f"blocks[{i}]"
        table = _table(_need(b, "table", where, str))
        block = Block(
            name=_need(b, "name", where, str),
            table=table,
            start=_need(b, "start", where, int),
            length=_need(b, "length", where, int),
            description=_need(b, "description", where, str),
            sim_only=bool(b.get("sim_only", False)),
            channel_base=b.get("channel_base"),
            channel_stride=b.get("channel_stride"),
        )
        if block.length <= 0 or block.end - 1 > MAX_ADDRESS:
            raise RegisterMapError(f"registers.toml: {where} ({block.name}) has a bad extent")
        if (block.channel_base is None) != (block.channel_stride is None):
            raise RegisterMapError(f"registers.toml: {where}: channel_base and channel_stride go together")
        if block.channel_base is not None and block.channel_stride is not None:
            last = block.channel_base + channels * block.channel_stride
            if block.channel_base < block.start or last > block.end:
                raise RegisterMapError(f"registers.toml: {where}: channel slots exceed the block")
        blocks.append(block)
    names = [b.name for b in blocks]
    if len(set(names)) != len(names):
        raise RegisterMapError("registers.toml: duplicate block names")
    for a in blocks:
        for b in blocks:
            if a is not b and a.table is b.table and a.start < b.end and b.start < a.end:
                raise RegisterMapError(f"registers.toml: blocks {a.name} and {b.name} overlap")
    by_block = {b.name: b for b in blocks}

    status_name = _need(meta, "status_block", "map", str)
    if status_name not in by_block or by_block[status_name].table is not Table.INPUT:
        raise RegisterMapError("registers.toml: map.status_block must name an input block")

    registers: list[Register] = []
    for table in Table:
        for i, spec in enumerate(doc.get(table.value, [])):
            where = f"{table.value}[{i}]"
            name = _need(spec, "name", where, str)
            where = f"{table.value}[{i}] ({name})"
            block_name = _need(spec, "block", where, str)
            if block_name not in by_block:
                raise RegisterMapError(f"registers.toml: {where}.block: no block {block_name!r}")
            block = by_block[block_name]
            if block.table is not table:
                raise RegisterMapError(f"registers.toml: {where}: block {block_name} is a {block.table.value} block")
            try:
                rtype = RegType(_need(spec, "type", where, str))
            except ValueError:
                raise RegisterMapError(f"registers.toml: {where}.type must be u16, i16 or u32") from None
            scale = float(spec.get("scale", 1))
            if not scale > 0:
                raise RegisterMapError(f"registers.toml: {where}.scale must be > 0")
            unit = _need(spec, "unit", where, str).strip()
            if not unit:
                raise RegisterMapError(f"registers.toml: {where}.unit must not be empty")
            rng = _need(spec, "range", where, list)
            if len(rng) != 2 or not all(isinstance(v, (int, float)) for v in rng) or rng[0] > rng[1]:
                raise RegisterMapError(f"registers.toml: {where}.range must be [min, max]")
            description = _need(spec, "description", where, str)
            default_access = "r" if table is Table.INPUT else "rw"
            try:
                access = Access(spec.get("access", default_access))
            except ValueError:
                raise RegisterMapError(f"registers.toml: {where}.access must be r, rw or w") from None
            if table is Table.INPUT and access is not Access.READ:
                raise RegisterMapError(f"registers.toml: {where}: input registers are read-only")
            bits = spec.get("bits")
            if bits is not None and bits not in bit_tables:
                raise RegisterMapError(f"registers.toml: {where}.bits: no bit table {bits!r}")
            enum_name = spec.get("enum")
            if enum_name is not None and enum_name not in enums:
                raise RegisterMapError(f"registers.toml: {where}.enum: no enum {enum_name!r}")
            default = spec.get("default")
            if table is Table.HOLDING and default is None:
                raise RegisterMapError(f"registers.toml: {where}.default is missing")
            per_channel = bool(spec.get("per_channel", False))
            if per_channel:
                if block.channel_base is None or block.channel_stride is None:
                    raise RegisterMapError(f"registers.toml: {where}: block {block_name} has no channel slots")
                offset = _need(spec, "offset", where, int)
                if not 0 <= offset or offset + rtype.words > block.channel_stride:
                    raise RegisterMapError(f"registers.toml: {where}.offset does not fit the channel slot")
                slots = [
                    (ch, f"ch{ch}.{name}", block.channel_base + ch * block.channel_stride + offset)
                    for ch in range(channels)
                ]
            else:
                if "offset" in spec:
                    raise RegisterMapError(f"registers.toml: {where}: offset is only for per_channel registers")
                offset = None
                slots = [(None, name, _need(spec, "address", where, int))]
            for ch, full, address in slots:
                reg = Register(
                    name=full,
                    base_name=name,
                    channel=ch,
                    table=table,
                    block=block_name,
                    address=address,
                    type=rtype,
                    scale=scale,
                    unit=unit,
                    min=float(rng[0]) if scale != 1 else rng[0],
                    max=float(rng[1]) if scale != 1 else rng[1],
                    access=access,
                    description=description,
                    default=default,
                    invalid_raw=spec.get("invalid"),
                    bits=bits,
                    enum=enum_name,
                    offset=offset,
                    sim_only=block.sim_only,
                )
                if not block.contains(reg.address, reg.words):
                    raise RegisterMapError(f"registers.toml: {full} at {address:#06x} is outside block {block_name}")
                if reg.raw_min < rtype.raw_min or reg.raw_max > rtype.raw_max:
                    raise RegisterMapError(f"registers.toml: {full}: range does not fit a {rtype.value}")
                if reg.invalid_raw is not None and reg.raw_min <= reg.invalid_raw <= reg.raw_max:
                    raise RegisterMapError(f"registers.toml: {full}: invalid marker lies inside the range")
                if default is not None:
                    reg.to_raw(default)  # range check of the default
                registers.append(reg)

    by_name: dict[str, Register] = {}
    for reg in registers:
        if reg.name in by_name:
            raise RegisterMapError(f"registers.toml: duplicate register name {reg.name!r}")
        by_name[reg.name] = reg
    for table in Table:
        used: dict[int, str] = {}
        for reg in registers:
            if reg.table is not table:
                continue
            for a in range(reg.address, reg.address + reg.words):
                if a in used:
                    raise RegisterMapError(
                        f"registers.toml: {reg.name} overlaps {used[a]} at {table.value} address {a:#06x}"
                    )
                used[a] = reg.name
    registers.sort(key=lambda r: (r.table.value, r.address))
    return RegisterMap(
        version=version,
        channels=channels,
        channel_names=channel_names,
        default_unit_address=unit_address,
        blocks=tuple(blocks),
        registers=tuple(registers),
        bit_tables=bit_tables,
        enums=enums,
        status_block_name=status_name,
        _by_name=by_name,
    )


def _load(path: Path) -> RegisterMap:
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise RegisterMapError(f"cannot read {path}: {exc}") from exc
    return parse_register_map(doc)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str) -> RegisterMap:
    return _load(Path(path))


def load_register_map(path: Path | str | None = None) -> RegisterMap:
    """The register map (cached per path). Default: the TOML shipped next to this module."""
    return _load_cached(str(Path(path) if path is not None else REGISTERS_TOML))


def decode_faults(bits: int) -> list[str]:
    """Names of the fault bits set in ``bits`` (the shipped map's ``[faults]`` table)."""
    return load_register_map().decode_faults(bits)


# ---- C header --------------------------------------------------------------------------------
def _c_ident(name: str) -> str:
    return name.upper().replace(".", "_")


def _c_int(value: int, signed: bool = False) -> str:
    """Unsigned registers' constants carry a u suffix; signed (i16) ones are plain ints."""
    if value < 0:
        return f"({value})"
    return str(value) if signed else f"{value}u"


def _num(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _c_comment(text: str, width: int = 96) -> list[str]:
    """A C block comment, wrapped: "/* first", " * next", ... ending in " */"."""
    words, lines, line = text.replace("*/", "* /").split(), [], ""
    for w in words:
        if line and 3 + len(line) + 1 + len(w) > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}" if line else w
    lines.append(line)
    out = [("/* " if i == 0 else " * ") + ln for i, ln in enumerate(lines)]
    out[-1] += " */"
    return out


def generate_header(rm: RegisterMap) -> str:
    """The C header for the firmware: addresses, per-channel offsets, raw ranges and defaults,
    fault bits and enums. Deterministic: equal maps give byte-identical text."""
    out: list[str] = [
        "/* GENERATED by `tland protocol regmap --write` from protocol/registers.toml. DO NOT EDIT.",
        " *",
        " * Modbus register map of the pad firmware. Addresses are 0-based PDU addresses.",
        " * Per-channel registers: REGMAP_<T>_CH_<NAME>(ch) gives the address, REGMAP_<T>_CH_<NAME>_OFF",
        " * the offset inside the channel slot of its block. Raw values: value = raw * scale.",
        " * u32 registers: high word at the lower address. Blocks marked SIM ONLY exist only in",
        " * the host build (padfw-sim).",
        " */",
        "#ifndef PADFW_REGMAP_H",
        "#define PADFW_REGMAP_H",
        "",
        f"#define REGMAP_VERSION {rm.version}u",
        f"#define REGMAP_CHANNELS {rm.channels}u",
        f"#define REGMAP_DEFAULT_UNIT_ADDRESS {rm.default_unit_address}u",
        "",
        "/* ---- blocks ---- */",
    ]
    for b in rm.blocks:
        t = "IN" if b.table is Table.INPUT else "HR"
        p = f"REGMAP_{t}_BLOCK_{_c_ident(b.name)}"
        out += _c_comment(f"{b.table.value} block {b.name}{' (SIM ONLY)' if b.sim_only else ''}: {b.description}")
        out.append(f"#define {p}_START 0x{b.start:04X}u")
        out.append(f"#define {p}_LEN {b.length}u")
        if b.channel_base is not None:
            out.append(f"#define {p}_CH_BASE 0x{b.channel_base:04X}u")
            out.append(f"#define {p}_CH_STRIDE {b.channel_stride}u")
    out.append(f"#define REGMAP_IN_STATUS_START REGMAP_IN_BLOCK_{_c_ident(rm.status_block_name)}_START")
    out.append(f"#define REGMAP_IN_STATUS_LEN REGMAP_IN_BLOCK_{_c_ident(rm.status_block_name)}_LEN")

    seen: set[str] = set()
    for table in Table:
        t = "IN" if table is Table.INPUT else "HR"
        out += ["", f"/* ---- {table.value} registers (per-channel ones as REGMAP_{t}_CH_*) ---- */"]
        for reg in rm.table(table):
            ch_part = "" if reg.channel is None else "CH_"
            ident = f"REGMAP_{t}_{ch_part}{_c_ident(reg.base_name)}"
            if ident in seen:
                continue
            seen.add(ident)
            kind = reg.type.value
            desc = f"{reg.base_name}: {kind}, scale {reg.scale:g} {reg.unit}, range [{_num(reg.min)}, {_num(reg.max)}]"
            if reg.sim_only:
                desc += ", SIM ONLY"
            if reg.access is Access.WRITE:
                desc += ", write-only"
            out += _c_comment(f"{desc}. {reg.description}")
            if reg.channel is None:
                out.append(f"#define {ident} 0x{reg.address:04X}u")
            else:
                block = rm.block(reg.block)
                out.append(f"#define {ident}_OFF {reg.offset}u")
                out.append(
                    f"#define {ident}(ch) (0x{block.channel_base:04X}u + {block.channel_stride}u * (unsigned)(ch) + {reg.offset}u)"
                )
            signed = reg.type is RegType.I16
            out.append(f"#define {ident}_RAW_MIN {_c_int(reg.raw_min, signed)}")
            out.append(f"#define {ident}_RAW_MAX {_c_int(reg.raw_max, signed)}")
            if reg.default is not None:
                out.append(f"#define {ident}_DEFAULT {_c_int(reg.to_raw(reg.default), signed)}")
            if reg.invalid_raw is not None:
                out.append(f"#define {ident}_INVALID {_c_int(reg.invalid_raw, signed)}")

    for tname, prefix in (("faults", "PAD_FAULT"), ("sim_faults", "PAD_SIM_FAULT")):
        out += ["", f"/* ---- bits of [{tname}] ---- */"]
        for d in rm.bits(tname):
            out.append(f"#define {prefix}_{_c_ident(d.name)} (1u << {d.bit}) /* {d.description} */")
    for e in rm.enums.values():
        out += ["", f"/* ---- enum {e.name} ---- */"]
        for m, v in e.values.items():
            out.append(f"#define REGMAP_{_c_ident(e.name)}_{_c_ident(m)} {v}u /* {e.descriptions[m]} */")
    out += ["", "#endif /* PADFW_REGMAP_H */", ""]
    return "\n".join(out)


# ---- command line ----------------------------------------------------------------------------
def cli(argv: list[str]) -> int:
    """``tland protocol regmap --write | --check [--header PATH]``."""
    from protocol.clikit import parser as make_parser

    parser = make_parser(
        "tland protocol regmap",
        description="Generate pad_firmware/include/regmap.h from protocol/registers.toml "
        "(--write), or fail when the committed header is stale (--check).",
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", action="store_true", help="write the header")
    group.add_argument("--check", action="store_true", help="exit 1 when the header differs from the TOML")
    parser.add_argument("--header", type=Path, default=HEADER_PATH, help="the C header to write or check")
    parser.add_argument("--toml", type=Path, default=REGISTERS_TOML, help="the register map TOML")
    args = parser.parse_args(argv)
    try:
        rm = load_register_map(args.toml)
    except RegisterMapError as exc:
        print(f"tland protocol regmap: {exc}", file=sys.stderr)
        return 1
    text = generate_header(rm)
    if args.write:
        args.header.parent.mkdir(parents=True, exist_ok=True)
        args.header.write_text(text, encoding="utf-8")
        print(f"wrote {args.header} ({len(rm.registers)} registers, map version {rm.version})")
        return 0
    try:
        current = args.header.read_text(encoding="utf-8")
    except OSError as exc:
        print(f"tland protocol regmap: {args.header} is missing ({exc.strerror}); run `tland protocol regmap --write`", file=sys.stderr)
        return 1
    if current != text:
        print(
            f"tland protocol regmap: {args.header} is stale: it differs from {args.toml}; "
            "run `tland protocol regmap --write` and commit it",
            file=sys.stderr,
        )
        return 1
    print(f"{args.header} is up to date ({len(rm.registers)} registers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli(sys.argv[1:]))
