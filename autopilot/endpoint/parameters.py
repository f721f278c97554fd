"""The parameter protocol (docs/contract.md §4.4): PARAM_REQUEST_LIST (sent out in
batches by `poll`), PARAM_REQUEST_READ by index or name, PARAM_SET with PARAM_VALUE
echoed to every ground station; changes persisted; refusals told as they happened
(the kept value echoed, PARAM_ERROR, and a STATUSTEXT with the reason); and the packed
parameter file ArduPilot serves over MAVLink FTP (`pack_params`, `@PARAM/param.pck`).
"""
from __future__ import annotations

import math
import struct

from ..common.events import Severity, StatusText
from ..mavlink.dialect import mav
from ..params import ALIASES, TYPE_LIMITS, ParamError, Params

BATCH = 40      # PARAM_VALUEs per poll while a list is going out

# AP_Filesystem_Param's packed format (docs/clients.md): header magic, types
PCK_MAGIC, PCK_MAGIC_DEFAULTS = 0x671B, 0x671C
PCK_TYPES = {"INT8": (1, "<b"), "INT16": (2, "<h"), "INT32": (3, "<i"), "REAL32": (4, "<f")}
MAV_TYPES = {"INT8": mav.MAV_PARAM_TYPE_INT8, "INT16": mav.MAV_PARAM_TYPE_INT16,
             "INT32": mav.MAV_PARAM_TYPE_INT32, "REAL32": mav.MAV_PARAM_TYPE_REAL32}


class ParamServer:
    def __init__(self, params: Params, storage, emit):
        self.p = params
        self.storage = storage
        self.emit = emit            # typed events out (refusal reasons)
        self.queue = []             # (link, peer, name) still to send
        self.defaults = Params()
        self.persisted: dict = {}   # what params.json holds: stored and PARAM_SET values

    # -- storage ----------------------------------------------------------------------------
    def load(self) -> None:
        """params.json over the table: unknown names and invalid values are dropped and
        told; the file is then moved aside (kept for inspection) and rewritten with the
        valid entries only."""
        data, problem = self.storage.load_checked("params.json", {}, _check_params_file)
        if problem:
            self.emit(StatusText(f"params.json: {problem}; moved aside, defaults used", Severity.ERROR))
            return
        bad = []
        for k, v in data.items():
            try:
                self.p.set(k, v)
                self.persisted[self.p.canonical(k)] = self.p[k]
            except ParamError as e:
                bad.append(str(e))
        if bad:
            self.storage.quarantine("params.json", "; ".join(bad))
            self.emit(StatusText(f"params.json: {len(bad)} entries refused ({bad[0]}); file moved aside",
                                 Severity.ERROR))
            self.save()

    def save(self) -> None:
        changed = {k: v for k, v in self.persisted.items() if self.defaults[k] != v}
        self.storage.save("params.json", changed)

    def set_volatile(self, name: str, value) -> None:
        """A value set by the vehicle itself (REQUEST_DATA_STREAM -> SRn_*): live and
        served, not persisted (as ArduCopter)."""
        self.p.set(name, value)

    # -- protocol ---------------------------------------------------------------------------
    def handle(self, m, link, peer):
        """-> [(link, peer | None, message)]"""
        t = m.get_type()
        out = []
        names = self.p.names()
        if t == "PARAM_REQUEST_LIST":
            self.queue = [(link, peer, n) for n in names]
        elif t == "PARAM_REQUEST_READ":
            name = param_name(m.param_id)
            idx = int(m.param_index)
            if idx >= 0:
                if idx < len(names):
                    out.append((link, peer, self.value(names[idx])))
                else:
                    out.append((link, peer, param_error(m, name, idx, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST)))
            elif self.p.spec(name):
                out.append((link, peer, self.value(name)))
            else:
                out.append((link, peer, param_error(m, name, -1, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST)))
        elif t == "PARAM_SET":
            name = param_name(m.param_id)
            spec = self.p.spec(name)
            if not spec:
                out.append((link, peer, param_error(m, name, -1, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST)))
                return out
            asked = m.param_value
            try:
                kept = self.p.set(name, asked)
                self.persisted[self.p.canonical(name)] = kept
                self.save()
                # a value outside the documented range is stored, as ArduCopter does, and told once
                warning = self.p.range_warning(name, kept)
                if warning:
                    self.emit(StatusText(warning, Severity.WARNING))
                elif spec.kind is int and kept != asked:
                    self.emit(StatusText(f"{name}: {asked:g} set as {kept} (integer parameter)", Severity.INFO))
            except ParamError as e:
                self.emit(StatusText(str(e), Severity.WARNING))
                err = mav.MAV_PARAM_ERROR_READ_ONLY if spec.readonly else mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
                out.append((link, peer, param_error(m, name, names.index(name), err)))
            # the value kept, to every ground station, under each of its names (ALIASES)
            canon = self.p.canonical(name)
            out += [(link, None, self.value(n)) for n in [name] + [a for a in _names_of(canon) if a != name]]
        return out

    def poll(self):
        out = list(self.queue[:BATCH])
        del self.queue[:BATCH]
        return [(link, peer, self.value(name)) for link, peer, name in out]

    def value(self, name: str):
        names = self.p.names()
        ptype = MAV_TYPES[self.p.spec(name).mav_type]
        return mav.MAVLink_param_value_message(name.encode(), float(self.p[name]), ptype,
                                               len(names), names.index(name))

    # -- the packed file (MAVLink FTP) ---------------------------------------------------------
    def packed(self, read_size: int = 239, with_defaults: bool = False) -> bytes:
        return pack_params(self.p, self.defaults, read_size, with_defaults)


def pack_params(params: Params, defaults: Params | None, read_size: int = 239, with_defaults: bool = False) -> bytes:
    """The parameters in ArduPilot's packed format (AP_Filesystem_Param): a header
    (magic, count, total), then per parameter a type/flags byte, a byte of the name
    length shared with the previous name and the rest's length - 1, the rest of the
    name, the value (and the default when it differs, with_defaults). Zero pad bytes
    keep a multi-byte value from crossing a read block of `read_size` bytes, so a block
    read again after a loss is the same."""
    names = params.names()
    body = bytearray()
    last = b""
    hdr_len = 6
    for name in names:
        spec = params.spec(name)
        nb = name.encode()
        common = 0
        while common < min(len(nb), len(last), 15) and nb[common] == last[common]:
            common += 1
        rest = nb[common:]
        if not rest:                  # a name equal to the previous one's start
            common -= 1
            rest = nb[common:]
        rest = rest[:16]
        is_int = spec.kind is int
        value = params[name]
        default = defaults[name] if defaults is not None else value
        add_default = with_defaults and default != value
        code, fmt = PCK_TYPES[spec.mav_type]
        data = struct.pack(fmt, _c_int(value, spec.mav_type) if is_int else _c_float(value))
        if add_default:
            data += struct.pack(fmt, _c_int(default, spec.mav_type) if is_int else _c_float(default))
        packed_len = 2 + len(rest) + len(data)
        if read_size > 0:
            end = len(body) + hdr_len + packed_len
            mod = end % read_size
            if 0 < mod < 4:
                body += b"\0" * (4 - mod)
        body.append(code | ((1 if add_default else 0) << 4))
        body.append(common | ((len(rest) - 1) << 4))
        body += rest + data
        last = nb
    header = struct.pack("<HHH", PCK_MAGIC_DEFAULTS if with_defaults else PCK_MAGIC, len(names), len(names))
    return header + bytes(body)


def unpack_params(data: bytes):
    """The inverse of pack_params (tests, tools) -> [(name, value, default | None)]."""
    magic, num, total = struct.unpack_from("<HHH", data, 0)
    with_defaults = magic == PCK_MAGIC_DEFAULTS
    i, last, out = 6, b"", []
    while i < len(data):
        if data[i] == 0:
            i += 1
            continue
        ptype, flags = data[i] & 0x0F, data[i] >> 4
        common, rest_len = data[i + 1] & 0x0F, (data[i + 1] >> 4) + 1
        name = last[:common] + data[i + 2:i + 2 + rest_len]
        i += 2 + rest_len
        fmt = {1: "<b", 2: "<h", 3: "<i", 4: "<f"}[ptype]
        size = struct.calcsize(fmt)
        value = struct.unpack_from(fmt, data, i)[0]
        i += size
        default = None
        if with_defaults and flags & 1:
            default = struct.unpack_from(fmt, data, i)[0]
            i += size
        out.append((name.decode(), value, default))
        last = name
    return out


def _c_int(v, ptype: str = "INT32") -> int:
    lo, hi = TYPE_LIMITS[ptype]
    return max(lo, min(hi, int(v)))


def _names_of(canon: str) -> list[str]:
    """Every name a value is served under: its own and its aliases."""
    return [canon] + [a for a, t in ALIASES.items() if t == canon]


def _c_float(v) -> float:
    f = float(v)
    return max(-3.4028234663852886e38, min(3.4028234663852886e38, f)) if math.isfinite(f) else f


def _check_params_file(data):
    if not isinstance(data, dict):
        return "not a mapping NAME: value"
    return None


def param_error(m, name: str, index: int, error: int):
    return mav.MAVLink_param_error_message(m.get_srcSystem(), m.get_srcComponent(), name.encode()[:16],
                                           max(-1, min(32767, index)), error)


def param_name(pid) -> str:
    if isinstance(pid, bytes):
        pid = pid.decode(errors="replace")
    return pid.split("\0", 1)[0].strip()
