"""`FIELD=VALUE` command-line items (`--perturb`, `--randomize`) split and checked against a dataclass's fields."""

from __future__ import annotations


def parse_assignments(items, known, flag: str, example: str) -> dict[str, str]:
    """{field: value text} of `items`; errors name the flag, the item and what was expected.

    `known` lists the accepted field names; a field may be given once.
    """
    known = list(known)
    out: dict[str, str] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key or not text:
            raise ValueError(f"{flag} {item!r}: expected FIELD=VALUE, e.g. {example}")
        if key not in known:
            raise ValueError(f"{flag} {item!r}: unknown field {key!r}; expected one of {', '.join(known)}")
        if key in out:
            raise ValueError(f"{flag}: field {key!r} given twice")
        out[key] = text
    return out
