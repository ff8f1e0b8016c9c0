"""The scene schema's building blocks: `Field`, `SceneError`, table validation and overrides.

`treesph.config` assembles the scene schema from these and every scene
generator (`treesph/scenes/`) declares its `[initial_conditions]` table with
them, so neither imports the other's module to validate a table.  Each
`Field` carries its documentation (`doc=`), from which the parameter pages
of the docs are generated (`docs/gen_parameters.py`), so the pages cannot
drift from what the code accepts.
"""
import copy
import math
import tomllib

REQUIRED = object()


class SceneError(ValueError):
    """A scene file or override that cannot run, with what is wrong and what is allowed."""


class Field:
    """One scene key: its kind, default, bounds and documentation."""

    def __init__(self, kind, default=REQUIRED, *, allowed=None, minimum=None, above=None, maximum=None,
                 doc="", items=None, length=None):
        self.kind = kind          # "int", "float", "str", "bool", "table", "list"
        self.default = default
        self.allowed = allowed
        self.minimum = minimum
        self.above = above
        self.maximum = maximum
        self.doc = doc
        #: lists: a Field every element must pass (its bounds apply to each), and the length required
        self.items = items
        self.length = length

    def check(self, value, where):
        kind = self.kind
        if kind == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SceneError(f"{where} = {value!r} must be a number")
            value = float(value)
            if not math.isfinite(value):
                raise SceneError(f"{where} = {value!r} must be finite")
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise SceneError(f"{where} = {value!r} must be an integer")
        elif kind == "str":
            if not isinstance(value, str):
                raise SceneError(f"{where} = {value!r} must be a string")
        elif kind == "bool":
            if not isinstance(value, bool):
                raise SceneError(f"{where} = {value!r} must be true or false")
        elif kind == "list":
            if not isinstance(value, list):
                raise SceneError(f"{where} = {value!r} must be a list")
            if self.length is not None and len(value) != self.length:
                raise SceneError(f"{where} = {value!r} must have {self.length} elements, got {len(value)}")
            if self.items is not None:
                # every element on its own: a NaN or a wrong type in a list is named with its index
                value = [self.items.check(item, f"{where}[{k}]") for k, item in enumerate(value)]
            return value
        if self.allowed is not None and value not in self.allowed:
            raise SceneError(f"{where} = {value!r} is not allowed; choose one of "
                             f"{', '.join(repr(a) for a in self.allowed)}")
        if self.minimum is not None and value < self.minimum:
            raise SceneError(f"{where} = {value!r} must be >= {self.minimum}")
        if self.above is not None and value <= self.above:
            raise SceneError(f"{where} = {value!r} must be > {self.above}")
        if self.maximum is not None and value > self.maximum:
            raise SceneError(f"{where} = {value!r} must be <= {self.maximum}")
        return value

    def describe(self):
        """The constraint in words (for the generated parameter pages)."""
        parts = []
        if self.allowed is not None:
            parts.append("one of " + ", ".join(f"`{a!r}`" for a in self.allowed))
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.above is not None:
            parts.append(f"> {self.above:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        return "; ".join(parts)


def validate_table(raw, schema, where):
    """Fill defaults into `raw` (a dict) according to `schema`; SceneError on anything wrong."""
    if not isinstance(raw, dict):
        raise SceneError(f"{where} must be a table, got {raw!r}")
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        if not where:
            raise SceneError(f"unknown section [{unknown[0]}]; allowed sections: {', '.join(sorted(schema))}")
        raise SceneError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(schema))}")
    out = {}
    for key, field in schema.items():
        label = f"{where}.{key}" if where else key
        if key in raw:
            if isinstance(field, dict):
                out[key] = validate_table(raw[key], field, label)
            else:
                out[key] = field.check(raw[key], label)
        elif isinstance(field, dict):
            out[key] = validate_table({}, field, label)
        elif field.default is REQUIRED:
            raise SceneError(f"{label} is required ({field.doc or field.kind})")
        else:
            out[key] = copy.deepcopy(field.default)
    return out


def parse_set(expression):
    """'section.key=value' -> (['section', 'key'], value); value in TOML syntax or a bare string."""
    if "=" not in expression:
        raise SceneError(f"--set {expression!r}: expected section.key=value")
    path, text = expression.split("=", 1)
    keys = [k.strip() for k in path.strip().split(".")]
    if len(keys) < 2 or not all(keys):
        raise SceneError(f"--set {expression!r}: the key must be section.key")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    return keys, value


def apply_override(raw, keys, value):
    table = raw
    for k in keys[:-1]:
        table = table.setdefault(k, {})
        if not isinstance(table, dict):
            raise SceneError(f"override {'.'.join(keys)}: {k!r} is not a table")
    table[keys[-1]] = value


def apply_overrides(raw, sets=(), overrides=None):
    """Apply command-line ``--set`` expressions, then Python ``section={key: value}`` overrides,
    to a raw (unvalidated) scene dict in place; the one place both kinds are interpreted."""
    for expression in sets:
        keys, value = parse_set(expression)
        apply_override(raw, keys, value)
    for section, values in (overrides or {}).items():
        if not isinstance(values, dict):
            raise SceneError(f"override {section}={values!r}: give a dict of keys, e.g. {section}={{'key': value}}")
        for key, value in values.items():
            apply_override(raw, [section, key], value)
    return raw
