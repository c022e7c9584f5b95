"""A MAVLink message as the JSON payload the log writes for it, computed once per message type and then cheaply.

The reference is `reference_payload(msg)`: `json.dumps(mavlink_dict(msg), separators=(",", ":"),
allow_nan=False)`, UTF-8. `payload(msg)` gives the same bytes, byte for byte (tests/test_recorder_encoding.py
holds it to that for every message type of the dialect and the edge cases), without building a dict or running
the JSON encoder: per message class, the field names and the JSON text around the values are made once (a bytes
%-template), and a message's values go into it with C-speed operations (a tuple out of the instance's __dict__, a
type check by set, a finiteness check by sum, the %-format). That is exact because json prints an exact int or
float as its repr, which is what `%a` prints too.

The fast path takes only what it can prove the same: numbers of exactly int or float (a bool, an IntEnum, a
numpy scalar would print otherwise), arrays that are lists of those, strings that are str (pymavlink decodes
char arrays), the field names the class declares. Anything else (a value murk's own code put into a message it
sends, a message class from outside the dialect) goes the reference way, which is also what raises ValueError or
TypeError for a value JSON cannot hold (the recorder writes its `unwritable` record for those).
"""

from __future__ import annotations

import json
import math
from json.encoder import encode_basestring_ascii
from operator import itemgetter

NULL = b"null"  # what the reference writes for a NaN or an infinity (mavlink_dict makes them None)
_NUMBER_TYPES = frozenset((int, float))
_REFERENCE = json.JSONEncoder(separators=(",", ":"), allow_nan=False)  # json.dumps(..., same arguments) is this
_isfinite = math.isfinite


def mavlink_dict(msg) -> dict:
    """The message's fields by name, as the log holds them: text (bytes decoded as UTF-8) for char arrays, None for
    a NaN or an infinity (JSON has neither), lists for arrays."""
    out = {}
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, bytes):
            v = v.decode("utf-8", errors="replace")
        elif isinstance(v, float) and not math.isfinite(v):
            v = None
        elif isinstance(v, list):
            v = [None if isinstance(x, float) and not math.isfinite(x) else x for x in v]
        out[name] = v
    return out


def reference_payload(msg) -> bytes:
    """The payload by definition; raises ValueError or TypeError where a value cannot be JSON."""
    return _REFERENCE.encode(mavlink_dict(msg)).encode()


def _tuple_getter(keys: list):
    """A getter that always gives a tuple (itemgetter of one key gives the bare item; of none, nothing)."""
    if len(keys) > 1:
        return itemgetter(*keys)
    if keys:
        one = itemgetter(keys[0])
        return lambda seq: (one(seq),)
    return lambda seq: ()


def _finite(numbers) -> bool:
    """Every number finite: a sum is finite only if each term is (one infinity or NaN makes it inf or NaN). A
    false "no" (finite values whose sum overflows, an int beyond a float's range) only costs the slower look."""
    try:
        return _isfinite(sum(numbers))
    except OverflowError:  # an int too large for a float: only murk's own code could put one in a message
        return False


def _number_text(v) -> bytes:
    """One exact int or float as the reference prints it (a NaN or an infinity is null)."""
    return NULL if type(v) is float and not _isfinite(v) else b"%a" % (v,)


def _rendered(values) -> tuple:
    """The values with every number already printed (for a message holding a NaN or an infinity)."""
    return tuple(_number_text(v) if type(v) in _NUMBER_TYPES else v for v in values)


def _array(values) -> bytes | None:
    """A list of exact ints and floats as the reference prints it, or None if it is anything else."""
    if type(values) is not list or not _NUMBER_TYPES.issuperset(map(type, values)):
        return None
    if _finite(values):
        return repr(values).replace(" ", "").encode()  # a list's repr is "[1, 2.5]": the items' reprs, ", "
    return b"[" + b",".join(map(_number_text, values)) + b"]"


def _text(value) -> bytes | None:
    """A char array (pymavlink makes it a str) as the reference prints it, or None if it is not a str (bytes put in
    by hand: the reference decodes them)."""
    return encode_basestring_ascii(value).encode() if type(value) is str else None


class _TypeEncoder:
    """One message class's templates: `{"name":%a,...}` with %s where an array or a string goes (`template`), and
    the same with %s for every value, printed beforehand (`rendered`, for a message with a NaN or an infinity)."""

    __slots__ = ("names", "template", "rendered", "values", "numbers", "arrays", "texts")

    def __init__(self, cls):
        names = cls.fieldnames
        self.names = names  # instances share the class's list: `msg.get_fieldnames() is names` says it is theirs
        # fieldtypes follow fieldnames, but array_lengths follow the wire order (ordered_fieldnames)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        template, rendered, numbers, arrays, texts = [], [], [], [], []
        for i, (name, ftype) in enumerate(zip(names, cls.fieldtypes, strict=True)):
            length = lengths[name]
            key = encode_basestring_ascii(name).encode().replace(b"%", b"%%") + b":"
            if ftype == "char":
                texts.append(i)
                slot = b"%s"
            elif length:
                arrays.append(i)
                slot = b"%s"
            else:
                numbers.append(i)
                slot = b"%a"
            template.append(key + slot)
            rendered.append(key + b"%s")
        self.template = b"{" + b",".join(template) + b"}"
        self.rendered = b"{" + b",".join(rendered) + b"}"
        self.values = _tuple_getter(list(names))  # out of the instance's __dict__, in field order
        self.arrays, self.texts = tuple(arrays), tuple(texts)
        # the number fields out of the values; None where every field is a number (the values are the numbers)
        self.numbers = _tuple_getter(numbers) if arrays or texts else None

    def encode(self, msg) -> bytes | None:
        """The payload, or None where this message is not one the templates can prove the same for."""
        if msg.get_fieldnames() is not self.names:
            return None
        try:
            values = self.values(msg.__dict__)
        except (KeyError, AttributeError):  # a field not in the instance's own __dict__: the reference reads it
            return None
        numbers = values if self.numbers is None else self.numbers(values)
        if not _NUMBER_TYPES.issuperset(map(type, numbers)):
            return None
        template = self.template
        if not _finite(numbers):
            values, template = _rendered(values), self.rendered
        if self.numbers is None:
            return template % values
        values = list(values)
        for i in self.arrays:
            values[i] = _array(values[i])
        for i in self.texts:
            values[i] = _text(values[i])
        if None in values:  # an array or a string of a kind the reference may print otherwise
            return None
        return template % tuple(values)


_ENCODERS: dict[type, _TypeEncoder | None] = {}  # message class -> its template (None: the class has no layout)


def _encoder(cls) -> _TypeEncoder | None:
    try:
        return _ENCODERS[cls]
    except KeyError:
        pass
    enc = None
    names = getattr(cls, "fieldnames", None)
    ordered = getattr(cls, "ordered_fieldnames", ())
    if (names and len(names) == len(getattr(cls, "fieldtypes", ())) == len(getattr(cls, "array_lengths", ()))
            and sorted(names) == sorted(ordered)):
        enc = _TypeEncoder(cls)
    _ENCODERS[cls] = enc
    return enc


def payload(msg) -> bytes:
    """The message's JSON payload, identical to `reference_payload(msg)`; raises what that raises (ValueError,
    TypeError) for a value JSON cannot hold."""
    enc = _ENCODERS.get(type(msg)) or _encoder(type(msg))
    if enc is not None:
        out = enc.encode(msg)
        if out is not None:
            return out
    return reference_payload(msg)
