"""The one XML parse for files handeye reads (ViSP camera files, URDF/xacro exports).

Neither format uses a DOCTYPE or entities, so both are refused before parsing: that closes
entity-expansion bombs and external entities, which ``xml.etree`` would otherwise honour in part.
"""

from __future__ import annotations

from ..errors import InputFileError


def parse_xml(text: str, path, what: str):
    """Parse ``text`` (read from ``path``) into an ``ElementTree`` root, or raise
    :class:`InputFileError`; ``what`` names the kind of file in the message."""
    import xml.etree.ElementTree as ET

    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise InputFileError(path, f"XML with a DOCTYPE or entities is refused ({what} has neither)")
    try:
        return ET.fromstring(text)
    except ET.ParseError as e:
        raise InputFileError(path, f"cannot parse XML: {e}") from None
