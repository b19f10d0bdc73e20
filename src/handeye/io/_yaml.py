"""The one YAML loader of every file handeye reads: safe (no ``!!python`` tags) and without
anchors and aliases; and the dumper of every YAML file it writes, which writes none.

``yaml.safe_load`` builds aliases as shared references, so a few hundred bytes of nested
aliases (a "billion laughs" file) describe 10^9 leaves that every consumer that walks the
data (a numeric conversion, a dump, the HTML report) then expands.  No file handeye reads
needs an alias, so they are refused at parse time, with the line and column of the first one.
Documents without a ``*`` cannot hold an alias and are parsed by libyaml's C loader when it
is available (fast on large files); the others by the pure-Python loader that refuses them.

A key given twice in one mapping is refused as well (PyYAML keeps the last one silently, so a
hand-edited or tampered file could say two things and mean the second), with the key and the
line of its second occurrence.
"""

from __future__ import annotations

import yaml

from ..errors import InputFileError


class AliasError(yaml.YAMLError):
    """A YAML alias (``*name``) in a file handeye reads."""


class DuplicateKeyError(yaml.YAMLError):
    """A key given twice in one YAML mapping of a file handeye reads."""


class _UniqueKeys:
    """Mixin of the loaders: a mapping that names a key twice is refused (line and key)."""

    def construct_mapping(self, node, deep=False):
        mapping = super().construct_mapping(node, deep=deep)
        if isinstance(node, yaml.MappingNode) and len(mapping) < len(node.value):
            seen = set()
            for key_node, _ in node.value:             # constructed already: cached, cheap
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    m = key_node.start_mark
                    raise DuplicateKeyError(f"line {m.line + 1}, column {m.column + 1}: key {str(key)[:80]!r} is "
                                            "given twice in one mapping (which one is meant?); keep one")
                seen.add(key)
        return mapping


class SafeLoader(_UniqueKeys, yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses aliases and repeated keys (subclass it to add
    constructors for a format)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            m = event.start_mark
            raise AliasError(f"line {m.line + 1}, column {m.column + 1}: YAML alias *{event.anchor} refused "
                             "(handeye reads no anchors or aliases: they can expand a small file into "
                             "billions of values); write the values out")
        return super().compose_node(parent, index)


if hasattr(yaml, "CSafeLoader"):
    class _CSafeLoader(_UniqueKeys, yaml.CSafeLoader):
        """libyaml's parser with the repeated-key check (a document without ``*`` holds no alias)."""
else:  # pragma: no cover - PyYAML built without libyaml
    _CSafeLoader = None


def _fast_loader(loader):
    if loader is not SafeLoader or _CSafeLoader is None:
        return loader
    return _CSafeLoader


def load(text: str, path=None, *, loader=SafeLoader):
    """Parse one YAML document with aliases and repeated keys refused.

    A parse error (or an alias) is an :class:`InputFileError` naming ``path`` and the parser's
    line and column (without ``path``: the ``yaml.YAMLError`` itself, for the caller to wrap).  ``loader``: :class:`SafeLoader` or a subclass of it.
    """
    if not (isinstance(loader, type) and issubclass(loader, SafeLoader)):
        from ..errors import ArgumentTypeError

        raise ArgumentTypeError("loader must be handeye.io._yaml.SafeLoader or a subclass of it")
    use = loader if "*" in text else _fast_loader(loader)
    try:
        return yaml.load(text, Loader=use)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        if path is None:
            raise
        raise InputFileError(path, f"cannot parse: {e}") from None
    except RecursionError:
        if path is None:
            raise AliasError("nested too deeply") from None
        raise InputFileError(path, "cannot parse: nested too deeply") from None


class SafeDumper(yaml.SafeDumper):
    """``yaml.SafeDumper`` that never writes an anchor or alias: an object that appears twice in
    the data is written out twice, so that every file handeye writes is one it reads back."""

    def ignore_aliases(self, data):
        return True


def dump(data, **kwargs) -> str:
    """``yaml.safe_dump`` without anchors and aliases (:class:`SafeDumper`)."""
    return yaml.dump(data, Dumper=SafeDumper, **kwargs)
